// What the views share: the open job and the objects that show it.
import { DecoderPool } from '../decode.js';

export const state = {
  params: null, // GET /params, indexed (form.js)
  job: null, // JobPublic of the open job
  images: null, // images.js JobImages
  feed: null, // tiles.js TileFeed
  progress: new Map(), // render -> progress.js RenderProgress
  stopEvents: null,
  viewer: null, // draw.js Viewer
  chart: null, // chart.js ConvergenceChart
  decoder: new DecoderPool(),
  admin: false, // the token may list workers (and sees every job's owner)
  openSeq: 0,
};
