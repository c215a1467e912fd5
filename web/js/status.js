// Job and render statuses as the API defines them: the JobStatus enum of the
// OpenAPI document, with `x-final` naming the statuses a job never leaves.
// Nothing else in the viewer spells a status.

let values = [];
let final = new Set();

/** Read the statuses from the OpenAPI document (api.getOpenApi()). */
export function setStatuses(openapi) {
  const schema = openapi?.components?.schemas?.JobStatus;
  if (!Array.isArray(schema?.enum) || !Array.isArray(schema['x-final'])) {
    throw new Error('the API schema has no JobStatus enum with x-final');
  }
  values = [...schema.enum];
  final = new Set(schema['x-final']);
}

export const statuses = () => values;
export const isFinal = (status) => final.has(status);
