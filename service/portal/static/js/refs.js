// Matrix references in a job spec ({"path": ...} in a CLI spec file, {"id": ...} for the service), where
// they sit, and which upload fills each one.

const REF_KEYS = new Set(['path', 'id', 'name']);

export function isRef(v) {
  return Boolean(v) && typeof v === 'object' && !Array.isArray(v) && ('path' in v || 'id' in v) &&
    Object.keys(v).every((k) => REF_KEYS.has(k));
}

/** A field's two names: by index ("substructures.0.mass", pydantic's locations) and as the service's
 * messages write it ("substructures[vehicle].mass": an array item by its name where it has one). */
export function childPaths(parent, key, container) {
  const index = parent.index ? `${parent.index}.${key}` : String(key);
  let named;
  if (Array.isArray(container)) {
    const item = container[key];
    const label = item && typeof item === 'object' && typeof item.name === 'string' ? item.name : key;
    named = `${parent.named}[${label}]`;
  } else {
    named = parent.named ? `${parent.named}.${key}` : String(key);
  }
  return { index, named };
}

/** Every reference of a spec: [{paths, ref}] in document order. */
export function references(spec) {
  const out = [];
  (function walk(value, paths) {
    if (isRef(value)) { out.push({ paths, ref: value }); return; }
    if (value && typeof value === 'object') {
      for (const key of Object.keys(value)) {
        const k = Array.isArray(value) ? Number(key) : key;
        walk(value[k], childPaths(paths, k, value));
      }
    }
  }(spec, { index: '', named: '' }));
  return out;
}

/** A DOF table slot (a CSV upload) or a matrix slot. */
export function wantsDofTable(named) {
  return /(^|\.)(dof_table|dtm_dofs)$/.test(named);
}

export function fits(meta, named) {
  return (meta.kind === 'dof_table') === wantsDofTable(named);
}

function splitName(path) {
  const base = path.split('/').pop();
  const dot = base.lastIndexOf('.');
  return dot > 0 ? { base, stem: base.slice(0, dot), ext: base.slice(dot + 1).toLowerCase() } : { base, stem: base, ext: '' };
}

/** The upload that fills a {"path": ...} reference: the newest of
 *  3. an upload of this tab whose relative path ends with the spec's path ("vehicle/mass.npz");
 *  2. one whose uploaded file has the spec path's file name;
 *  1. a matrix (of any session) named as the file's stem, in its format.
 * An OP4 reference's "name" must match too. Returns {id, how, ambiguous} or null. */
export function matchUpload(ref, named, matrices, pathOf) {
  if (!ref.path) return null;
  const want = ref.path.replace(/^\.?\//, '');
  const { base, stem, ext } = splitName(want);
  let best = null;
  for (const m of matrices) {                        // newest first
    if (!fits(m, named)) continue;
    if (ref.name && ![m.name, m.op4_name].some((n) => n && n.toLowerCase() === ref.name.toLowerCase())) continue;
    const from = (pathOf(m.id) || '').replace(/^\//, '');
    let score = 0;
    if (from && (from === want || from.endsWith(`/${want}`))) score = 3;
    else if (from && splitName(from).base === base) score = 2;
    else if (m.name === stem && m.format === ext) score = 1;
    else if (ref.name && m.format === 'op4' && ext === 'op4') score = 1;
    if (!score) continue;
    if (!best || score > best.score) best = { id: m.id, score, ambiguous: false };
    else if (score === best.score) best.ambiguous = true;
  }
  if (!best) return null;
  const how = { 3: `uploaded from ${want}`, 2: `uploaded as ${base}`, 1: `named ${stem}, ${ext}` }[best.score];
  return { id: best.id, how: best.ambiguous ? `${how} (the newest of several)` : how };
}

/** Where a 422 points: candidate field names, the most precise first. From the message's leading
 * "where:" (the service's own errors) and from pydantic's details[0].loc. */
export function errorFields(body) {
  const named = [];
  const index = [];
  const where = /^([A-Za-z_][^:]*?): /.exec(body?.message || '');
  if (where) {
    let p = where[1].trim();
    while (p) {
      named.push(p);
      const cut = Math.max(p.lastIndexOf('.'), p.lastIndexOf('['));
      p = cut > 0 ? p.slice(0, cut) : '';
    }
  }
  const loc = body?.details?.[0]?.loc;
  if (Array.isArray(loc)) {
    const parts = loc.filter((x) => x !== 'body').map(String);
    for (let n = parts.length; n > 0; n -= 1) index.push(parts.slice(0, n).join('.'));
  }
  return { named, index };
}
