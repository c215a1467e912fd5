// The page's entry point: the token, the statuses from the API schema, the
// views (form.js, jobs.js, job.js, workers.js, controls.js), and the address
// fragment `#job=ID` (followed when it changes; `token=` is taken out of it).
import * as api from '../api.js';
import { takeFragment, parseFragment, formatFragment } from '../auth.js';
import { setStatuses, isFinal } from '../status.js';
import { Viewer } from '../draw.js';
import { ConvergenceChart } from '../chart.js';
import { $, showError } from './dom.js';
import { state } from './state.js';
import { initTokenDialog, hasToken } from './token.js';
import { initForm } from './form.js';
import { initJobList, refreshJobs } from './jobs.js';
import { initJobView, openJob, cancelJob } from './job.js';
import { initControls } from './controls.js';
import { refreshWorkers } from './workers.js';
import { askToken } from '../auth.js';

/** Show a job and put it in the address bar (without any token). */
function showJob(id) {
  const params = parseFragment(location.hash);
  if (params.get('job') !== id) {
    params.set('job', id);
    history.replaceState(history.state, '', `${location.pathname}${location.search}${formatFragment(params)}`);
  }
  return openJob(id);
}

function followFragment() {
  const id = takeFragment().get('job');
  if (id && id !== state.job?.id && id !== $('#job-view').dataset.jobId) openJob(id);
}

async function start() {
  initTokenDialog();
  const fragment = takeFragment();
  if (!hasToken()) await askToken('This service may ask for an API token.').catch(() => {});
  state.viewer = new Viewer($('#panels'));
  state.chart = new ConvergenceChart($('#chart'));
  initControls();
  initJobView();
  initJobList({ open: showJob, cancel: cancelJob });
  $('#error-close').addEventListener('click', () => ($('#error-banner').hidden = true));
  $('#chart-x').addEventListener('change', (e) => state.chart.setXAxis(e.target.value));
  window.addEventListener('error', (e) => showError(e.error ?? e.message));
  window.addEventListener('unhandledrejection', (e) => showError(e.reason));
  window.addEventListener('hashchange', followFragment);

  const openapi = await api.getOpenApi();
  setStatuses(openapi);
  await refreshWorkers(); // first: it tells whether the job list shows owners
  const [jobs] = await Promise.all([
    refreshJobs(),
    initForm({ openapi, onSubmitted: async (job) => {
      await refreshJobs();
      await showJob(job.id);
    } }).catch(showError),
  ]);
  // Without a job in the address, open the newest one still running (what
  // `make run` just submitted), else the newest.
  const id = fragment.get('job') ?? (jobs.find((j) => !isFinal(j.status)) ?? jobs[0])?.id;
  if (id) await showJob(id);
}

// Hooks for tests and tooling (stable, not scraped from text).
window.snell = {
  state,
  openJob: showJob,
  displayed: (render, x, y) => state.viewer?.displayed(render, x, y),
  frameStats: () => ({ ...state.viewer.stats, decoder: state.decoder.mode, feed: state.feed?.stats }),
  view: () => ({ ...state.viewer.view, cssZoom: state.viewer.zoom, panels: state.viewer.panels.map((p) => ({ width: p.canvas.width, height: p.canvas.height })) }),
  pixelLabels: () => state.viewer.labels,
};

start().then(
  () => (window.snellReady = true),
  (err) => {
    window.snellReady = true;
    showError(err);
  },
);
