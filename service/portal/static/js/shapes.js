// A case's mode-shape download (freefree.shapes, GET /v1/jobs/{id}/shapes?case=NAME): "FFSHAPE1", a
// little-endian uint32 header length, the JSON header, padding to 8 bytes, then float32
// values[mode, grid, component] in C order (NaN where a grid lacks a component). The values stay one
// Float32Array over the downloaded bytes, and a mode is a view into it: nothing is copied per mode. No DOM.

import { authHeaders, errorOf } from './api.js';

const MAGIC = 'FFSHAPE1';
const PREAMBLE = MAGIC.length + 4;
const LITTLE_ENDIAN = new Uint8Array(new Uint16Array([1]).buffer)[0] === 1;

function fail(why) {
  throw new Error(`not a readable mode-shape file: ${why}`);
}

/** The float32 values at `start`: a view on a little-endian machine, else a byte-swapped copy. */
function floats(buffer, start, count) {
  if (LITTLE_ENDIAN) return new Float32Array(buffer, start, count);
  const data = new DataView(buffer, start, count * 4);
  return Float32Array.from({ length: count }, (_, i) => data.getFloat32(4 * i, true));
}

/** One case's shapes, read from the download's bytes (an ArrayBuffer). */
export class ModeShapes {
  constructor(buffer) {
    const bytes = new Uint8Array(buffer);
    if (bytes.length < PREAMBLE || String.fromCharCode(...bytes.subarray(0, MAGIC.length)) !== MAGIC) {
      fail('the FFSHAPE1 magic bytes are missing');
    }
    const length = new DataView(buffer).getUint32(MAGIC.length, true);
    const start = PREAMBLE + length;
    if (start > bytes.length || start % 4) fail(`header length ${length} does not fit the file`);
    const header = JSON.parse(new TextDecoder().decode(bytes.subarray(PREAMBLE, start)));
    const [nModes, nGrids, nComponents] = header.shape || [];
    const count = nModes * nGrids * nComponents;
    if (header.dtype !== 'float32' || !Number.isInteger(count) || buffer.byteLength - start !== 4 * count) {
      fail(`shape ${JSON.stringify(header.shape)} of ${header.dtype} does not match ${buffer.byteLength - start} bytes`);
    }
    this.header = header;
    this.caseName = header.case;
    this.modes = header.modes;
    this.nModes = nModes;
    this.nGrids = nGrids;
    this.nComponents = nComponents;
    this.grids = header.grids;
    this.values = floats(buffer, start, count);
    this.xyz = Float32Array.from(header.xyz.flat());
    // where components 1, 2, 3 (the translations) sit in a grid's row; -1 where the model has none
    this.translation = [1, 2, 3].map((c) => header.components.indexOf(c));
    this.edges = Uint32Array.from((header.edges || []).flat());
    const surface = header.free_surface || { grids: [], xyz: [], heights: [] };
    this.surface = {
      grids: surface.grids,
      n: surface.grids.length,
      xyz: Float32Array.from(surface.xyz.flat()),
      heights: Float32Array.from(surface.heights.flat()),
    };
  }

  /** values[k] as a Float32Array view: grid i's component j at [i * nComponents + j]. */
  mode(k) {
    const size = this.nGrids * this.nComponents;
    return this.values.subarray(k * size, (k + 1) * size);
  }

  /** The free surface's vertical displacements in mode k (a view). */
  heights(k) {
    return this.surface.heights.subarray(k * this.surface.n, (k + 1) * this.surface.n);
  }
}

/** A loader that fetches each case's download once (with the API key) and keeps the answer: one request per
 * case, whatever the views ask for. */
export function shapesLoader() {
  const cache = new Map();
  return function load(url) {
    if (!cache.has(url)) {
      const pending = fetch(url, { headers: authHeaders(), cache: 'no-store' })
        .then(async (res) => {
          if (!res.ok) throw await errorOf(res);
          return new ModeShapes(await res.arrayBuffer());
        });
      pending.catch(() => cache.delete(url));         // a failed download may be asked for again
      cache.set(url, pending);
    }
    return cache.get(url);
  };
}
