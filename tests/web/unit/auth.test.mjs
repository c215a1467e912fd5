import { test } from 'node:test';
import assert from 'node:assert/strict';
import { takeFragment, parseFragment, formatFragment, token, setToken, authHeaders, askToken, setAsker } from '../../../web/js/auth.js';

test('the token leaves the fragment, the job stays', () => {
  const replaced = [];
  const loc = { hash: '#token=s3cr%2Bt&job=abc', pathname: '/', search: '' };
  const history = { state: null, replaceState: (s, t, url) => replaced.push(url) };
  const params = takeFragment(loc, history);
  assert.equal(params.get('job'), 'abc');
  assert.equal(params.has('token'), false);
  assert.equal(token(), 's3cr+t');
  assert.deepEqual(replaced, ['/#job=abc']);
  assert.deepEqual(authHeaders({ Accept: 'x' }), { Accept: 'x', Authorization: 'Bearer s3cr+t' });
});

test('a fragment without a token is left alone; the old #job=ID form still reads', () => {
  const history = { replaceState: () => assert.fail('nothing to remove') };
  assert.equal(takeFragment({ hash: '#job=abc', pathname: '/', search: '' }, history).get('job'), 'abc');
  assert.equal(formatFragment(parseFragment('#job=a%20b')), '#job=a+b');
  assert.equal(formatFragment(new Map()), '');
});

test('no token, no header; concurrent asks share one question', async () => {
  setToken('');
  assert.deepEqual(authHeaders(), {});
  let asked = 0;
  setAsker(async () => {
    asked++;
    return 'new';
  });
  const [a, b] = await Promise.all([askToken('401'), askToken('401')]);
  assert.equal(asked, 1);
  assert.equal(a, 'new');
  assert.equal(b, 'new');
  assert.equal(token(), 'new');
});
