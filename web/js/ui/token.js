// Asking for the API token (contract 3d): a dialog, shown when the page has
// no token or the API answered 401. "Go on without" suits a service that
// does not ask for tokens; a 401 then asks again.
import { setAsker, token } from '../auth.js';
import { $ } from './dom.js';

export function initTokenDialog() {
  const dialog = $('#token-dialog');
  setAsker((reason) => new Promise((resolve) => {
    $('#token-reason').textContent = reason ?? '';
    $('#token-input').value = '';
    dialog.returnValue = '';
    dialog.addEventListener('close', () => {
      resolve(dialog.returnValue === 'ok' ? $('#token-input').value.trim() : '');
    }, { once: true });
    dialog.showModal();
    $('#token-input').focus();
  }));
}

export const hasToken = () => Boolean(token());
