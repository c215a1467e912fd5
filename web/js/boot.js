// Never a blank page: say so when the viewer's modules did not start.
// A classic script of its own, because the CSP allows no inline script.
window.setTimeout(function () {
  if (window.snellReady) return;
  var banner = document.getElementById('error-banner');
  var text = document.getElementById('error-text');
  text.textContent = 'The viewer\u2019s scripts did not load. Run `npm ci` in web/ (deploy/setup.sh does), then reload.';
  banner.hidden = false;
}, 8000);
