// Server-sent events read with fetch(), because EventSource cannot send an
// Authorization header (contract 3d). The parser follows the WHATWG
// event-stream format: lines of `field: value`, an empty line dispatches,
// `:` starts a comment, `id` sets the id a reconnect resumes from.

export class EventStreamParser {
  constructor(onEvent) {
    this.onEvent = onEvent;
    this.buffer = '';
    this.reset();
    this.lastId = '';
  }

  reset() {
    this.type = '';
    this.data = [];
  }

  /** Feed decoded text; complete events are dispatched as they end. */
  push(text) {
    this.buffer += text;
    let start = 0;
    for (;;) {
      const nl = this.buffer.slice(start).search(/\r\n|\r|\n/);
      if (nl < 0) break;
      const end = start + nl;
      const line = this.buffer.slice(start, end);
      const crlf = this.buffer.startsWith('\r\n', end);
      // A lone \r at the very end may be the first half of \r\n: wait for more.
      if (!crlf && this.buffer[end] === '\r' && end + 1 === this.buffer.length) break;
      start = end + (crlf ? 2 : 1);
      this.line(line);
    }
    this.buffer = this.buffer.slice(start);
  }

  line(line) {
    if (line === '') {
      if (this.data.length) {
        this.onEvent({ type: this.type || 'message', data: this.data.join('\n'), id: this.lastId });
      }
      this.reset();
      return;
    }
    if (line.startsWith(':')) return;
    const colon = line.indexOf(':');
    const field = colon < 0 ? line : line.slice(0, colon);
    let value = colon < 0 ? '' : line.slice(colon + 1);
    if (value.startsWith(' ')) value = value.slice(1);
    if (field === 'event') this.type = value;
    else if (field === 'data') this.data.push(value);
    else if (field === 'id' && !value.includes('\0')) this.lastId = value;
  }
}

/** Read a fetch Response's body as an event stream until it ends or the signal aborts. */
export async function readEventStream(response, parser) {
  const reader = response.body.getReader();
  const decoder = new TextDecoder();
  try {
    for (;;) {
      const { value, done } = await reader.read();
      if (done) break;
      parser.push(decoder.decode(value, { stream: true }));
    }
    parser.push(decoder.decode());
  } finally {
    reader.releaseLock();
  }
}
