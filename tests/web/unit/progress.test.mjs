import { test } from 'node:test';
import assert from 'node:assert/strict';
import { RenderProgress } from '../../../web/js/progress.js';

// 3x2 tiles of 16 (the last column 8 wide): 40x32 pixels.
const job = { width: 40, height: 32, tile_size: 16, tiles_x: 3, tiles_y: 2 };
const render = { passes_done: 1, passes_total: 3, tiles_per_pass: 6, tiles_done_current_pass: 0, samples: 1 };

test('tiles count in the current pass between status snapshots, once each', () => {
  const p = new RenderProgress(job, render);
  p.tile({ index: 0, pass: 1, samples: 3 });
  p.tile({ index: 0, pass: 1, samples: 3 });
  p.tile({ index: 2, pass: 1, samples: 3 });
  p.tile({ index: 1, pass: 2, samples: 7 }); // the next pass may start early
  const v = p.view;
  assert.equal(v.passes_done, 1);
  assert.equal(v.tiles_done_current_pass, 2);
  // Mean samples per pixel: tiles 0 (256 px) and 2 (128 px) at 3, tile 1 (256 px) at 7, the rest at 1.
  assert.equal(v.samples, (256 * 3 + 128 * 3 + 256 * 7 + (1280 - 640) * 1) / 1280);
});

test('a pass the tile events show complete moves on before its status event', () => {
  const p = new RenderProgress(job, render);
  for (let t = 0; t < 6; t++) p.tile({ index: t, pass: 1, samples: 3 });
  p.tile({ index: 4, pass: 2, samples: 7 });
  assert.deepEqual([p.view.passes_done, p.view.tiles_done_current_pass], [2, 1]);
  p.status({ ...render, passes_done: 2, tiles_done_current_pass: 3, samples: 3 });
  assert.deepEqual([p.view.passes_done, p.view.tiles_done_current_pass], [2, 3], 'the snapshot knows more');
  p.status({ ...render, passes_done: 3, tiles_done_current_pass: 0, samples: 7 });
  assert.deepEqual([p.view.passes_done, p.view.tiles_done_current_pass, p.view.samples], [3, 0, 7]);
});
