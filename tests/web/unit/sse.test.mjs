import { test } from 'node:test';
import assert from 'node:assert/strict';
import { EventStreamParser, readEventStream } from '../../../web/js/sse.js';

test('events split anywhere, comments, CRLF, multi-line data and ids', () => {
  const got = [];
  const p = new EventStreamParser((e) => got.push(e));
  const text = ': keep-alive\n\nid: 1-0\nevent: tile\ndata: {"a":\ndata: 1}\n\r\nid: 2-0\r\nevent: end\r\ndata:{}\r\n\r\n';
  for (let i = 0; i < text.length; i += 3) p.push(text.slice(i, i + 3));
  assert.deepEqual(got, [
    { type: 'tile', data: '{"a":\n1}', id: '1-0' },
    { type: 'end', data: '{}', id: '2-0' },
  ]);
  assert.equal(p.lastId, '2-0');
});

test('an event without data is not dispatched; one without a type is a message', () => {
  const got = [];
  const p = new EventStreamParser((e) => got.push(e));
  p.push('event: status\n\ndata: x\n\n');
  assert.deepEqual(got, [{ type: 'message', data: 'x', id: '' }]);
});

test('a response body is read to its end', async () => {
  const got = [];
  const body = new Response('event: status\ndata: {"id": "j"}\n\nevent: end\ndata: {}\n\n');
  await readEventStream(body, new EventStreamParser((e) => got.push(e.type)));
  assert.deepEqual(got, ['status', 'end']);
});
