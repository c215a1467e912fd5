// Number formats the page shows (and tests read back from data attributes).

/** A linear radiance value: 4 significant digits, exponent form when tiny or huge. */
export function formatLinear(v) {
  if (v === null || v === undefined) return '';
  if (Number.isNaN(v)) return 'NaN';
  if (!Number.isFinite(v)) return v > 0 ? 'Inf' : '-Inf';
  if (v === 0) return '0';
  const a = Math.abs(v);
  return a >= 1e-3 && a < 1e5 ? v.toPrecision(4) : v.toExponential(3);
}

export function formatSeconds(s) {
  if (s === null || s === undefined || !Number.isFinite(s)) return '–';
  if (s < 60) return `${s.toFixed(1)} s`;
  const m = Math.floor(s / 60);
  return `${m} min ${Math.round(s - 60 * m)} s`;
}

export function formatError(e) {
  return e === null || e === undefined || !Number.isFinite(e) ? '–' : e.toExponential(2);
}

/**
 * A render's error estimate as the service reports it: rel_error with its 95%
 * interval, and "variance only" when the integrator is biased (pm), so that the
 * number is not read as the whole error.
 */
export function formatEstimate(r) {
  if (!r || r.rel_error === null || r.rel_error === undefined || !Number.isFinite(r.rel_error)) return '–';
  const band = Array.isArray(r.rel_error_interval) && r.rel_error_interval.length === 2
    ? ` [${formatError(r.rel_error_interval[0])}, ${formatError(r.rel_error_interval[1])}]` : '';
  const kind = r.error_kind === 'variance only' ? ' (variance only)' : '';
  return `${formatError(r.rel_error)}${band}${kind}`;
}
