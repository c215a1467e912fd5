// The workers: a count in the header and, for a token that may list them
// (an admin), a table. A user's token gets 403 from /workers: the header
// then says nothing more.
import * as api from '../api.js';
import { formatSeconds } from '../format.js';
import { $, el } from './dom.js';
import { state } from './state.js';

const REFRESH_MS = 5000;
let timer = null;

export async function refreshWorkers() {
  clearTimeout(timer);
  try {
    const { workers } = await api.listWorkers();
    state.admin = true;
    const w = $('#workers');
    w.dataset.count = String(workers.length);
    w.textContent = `workers: ${workers.length}`;
    $('#workers-card').hidden = false;
    $('#workers-table tbody').replaceChildren(...workers.map((k) => el('tr', { dataset: { worker: k.worker_id, state: k.state } },
      el('td', { title: k.host }, k.worker_id), el('td', {}, k.state), el('td', {}, String(k.threads)),
      el('td', {}, String(k.tiles_done)), el('td', {}, k.samples_per_s.toPrecision(3)),
      el('td', {}, `${formatSeconds(k.last_heartbeat_s_ago)} ago`))));
    timer = setTimeout(refreshWorkers, REFRESH_MS);
  } catch (err) {
    state.admin = false;
    $('#workers-card').hidden = true;
    if (err instanceof api.ApiError && (err.status === 403 || err.status === 401)) return;
    timer = setTimeout(refreshWorkers, REFRESH_MS); // the service may be restarting
  }
}
