// Time-series plots on a canvas, no dependencies: each series keeps up to `capacity` points in
// typed-array rings, and min/max buckets one pixel column wide updated as points arrive, so a
// draw costs one step per pixel column whatever the history (10 minutes of 10 Hz data is 6000
// points per series). The series are written as pixels (ImageData) on an opaque canvas: a
// software canvas (headless chromium, --disable-gpu) then does one copy per plot instead of
// thousands of anti-aliased rectangles.
// Exposes window.LivePlot: new LivePlot(canvas, {title, unit, scale}), .series(key, label,
// colour, dashed), .push(key, t_s, value), .draw(t_now_s, window_s).
(function () {
  'use strict';
  const PALETTE = ['#1f77b4', '#d62728', '#2ca02c', '#ff7f0e', '#9467bd', '#8c564b'];
  const GAP_COLUMNS = 12; // samples further apart than this are not joined (a real gap)

  class Ring {
    constructor(capacity) {
      this.t = new Float64Array(capacity);
      this.v = new Float64Array(capacity);
      this.start = 0;
      this.size = 0;
      this.capacity = capacity;
    }
    push(t, v) {
      const i = (this.start + this.size) % this.capacity;
      this.t[i] = t;
      this.v[i] = v;
      if (this.size < this.capacity) this.size++;
      else this.start = (this.start + 1) % this.capacity;
    }
    at(k) {
      const i = (this.start + k) % this.capacity;
      return [this.t[i], this.v[i]];
    }
    last() { return this.size ? this.at(this.size - 1) : null; }
  }

  // Buckets: the min and max of the samples in each time-aligned interval of dt seconds (one
  // pixel column at the current span), in typed-array rings of `slots` entries indexed by
  // bucket number modulo slots, so a lookup is an array read and old buckets are overwritten,
  // never pruned. `slots` covers twice the span: a draw reads the last span's worth.
  function resetBuckets(s, dt, slots) {
    s.dt = dt;
    s.slots = slots;
    s.keys = new Float64Array(slots).fill(NaN);
    s.mins = new Float64Array(slots);
    s.maxs = new Float64Array(slots);
    const r = s.ring;
    for (let k = 0; k < r.size; k++) {
      const i = (r.start + k) % r.capacity;
      addToBucket(s, r.t[i], r.v[i]);
    }
  }

  function addToBucket(s, t, v) {
    const b = Math.floor(t / s.dt);
    const slot = b % s.slots;
    const key = s.keys[slot];
    if (key === b) {
      if (v < s.mins[slot]) s.mins[slot] = v;
      if (v > s.maxs[slot]) s.maxs[slot] = v;
    } else if (!(key > b)) { // empty or older: this bucket replaces it (a newer one stays)
      s.keys[slot] = b;
      s.mins[slot] = v;
      s.maxs[slot] = v;
    }
  }

  // '#rrggbb' as one pixel of a Uint32Array over ImageData bytes (r, g, b, a in memory).
  const LITTLE_ENDIAN = new Uint8Array(new Uint32Array([1]).buffer)[0] === 1;
  function pixel(hex) {
    const n = parseInt(hex.slice(1), 16), r = (n >> 16) & 255, g = (n >> 8) & 255, b = n & 255;
    return (LITTLE_ENDIAN ? ((255 << 24) | (b << 16) | (g << 8) | r)
      : ((r << 24) | (g << 16) | (b << 8) | 255)) >>> 0;
  }
  const WHITE = pixel('#ffffff'), GRID = pixel('#dddddd');

  // Axis labels with as many decimals as a quarter of the range needs.
  function labelDigits(range) {
    const step = range / 4;
    return step > 0 ? Math.min(6, Math.max(0, Math.ceil(-Math.log10(step)) + 1)) : 2;
  }

  class LivePlot {
    constructor(canvas, options) {
      this.canvas = canvas;
      // Opaque: the compositor copies it instead of blending it over the page.
      this.context = canvas.getContext('2d', { alpha: false });
      this.title = options.title;
      this.unit = options.unit || '';
      this.scale = options.scale || 1;
      this.capacity = options.capacity || 12000;
      this.list = [];
      this.byKey = {};
      this.draws = 0;
      this.image = null;
    }
    series(key, label, colour, dashed) {
      if (!this.byKey[key]) {
        const c = colour || PALETTE[this.list.length % PALETTE.length];
        const s = {
          key, label, colour: c, pixel: pixel(c), dashed: !!dashed,
          ring: new Ring(this.capacity), dt: 0, slots: 0, keys: null, mins: null, maxs: null,
          colMin: null, colMax: null,
        };
        this.byKey[key] = s;
        this.list.push(s);
      }
      return this.byKey[key];
    }
    push(key, t, value) {
      const s = this.byKey[key];
      if (!s || !Number.isFinite(value)) return;
      const v = value * this.scale;
      s.ring.push(t, v);
      if (s.dt > 0) addToBucket(s, t, v);
    }
    points() { return this.list.reduce((n, s) => n + s.ring.size, 0); }

    // Draws the last `span` s up to `now` (s since the epoch). The series are written as
    // pixels into one ImageData (one min..max bar per device-pixel column, joined across
    // columns without a sample) and put at once; text is drawn over it. A draw visits
    // columns, not points: its cost does not grow with the history kept.
    draw(now, span) {
      const c = this.canvas;
      const ratio = window.devicePixelRatio || 1;
      const width = c.clientWidth, height = c.clientHeight;
      const W = Math.max(1, Math.round(width * ratio)), H = Math.max(1, Math.round(height * ratio));
      if (c.width !== W) c.width = W;
      if (c.height !== H) c.height = H;
      const g = this.context;
      if (!this.image || this.image.width !== W || this.image.height !== H) {
        this.image = g.createImageData(W, H);
        this.pixels = new Uint32Array(this.image.data.buffer);
      }
      const px = this.pixels;
      px.fill(WHITE);
      const left = 56, right = 8, top = 20, bottom = 18; // CSS pixels
      const L = Math.round(left * ratio), T = Math.round(top * ratio);
      const cols = Math.max(1, W - L - Math.round(right * ratio));
      const rows = Math.max(1, H - T - Math.round(bottom * ratio));
      const tStart = performance.now();
      const dt = span / cols;
      const first = Math.floor((now - span) / dt), last = Math.floor(now / dt);
      const slots = 2 * cols + 4;
      let lo = Infinity, hi = -Infinity;
      for (const s of this.list) {
        if (s.dt !== dt || s.slots !== slots) resetBuckets(s, dt, slots);
        if (!s.colMin || s.colMin.length !== cols) {
          s.colMin = new Float64Array(cols);
          s.colMax = new Float64Array(cols);
        }
        const mins = s.colMin, maxs = s.colMax, keys = s.keys;
        mins.fill(Infinity);
        maxs.fill(-Infinity);
        for (let b = first; b <= last; b++) {
          const slot = b % slots;
          if (keys[slot] !== b) continue;
          const x = b - first < cols ? b - first : cols - 1;
          const a = s.mins[slot], z = s.maxs[slot];
          if (a < mins[x]) mins[x] = a;
          if (z > maxs[x]) maxs[x] = z;
          if (a < lo) lo = a;
          if (z > hi) hi = z;
        }
      }
      const tBuckets = performance.now();
      if (!Number.isFinite(lo)) { lo = 0; hi = 1; }
      if (hi - lo < 1e-12 * Math.max(1, Math.abs(hi))) { // flat: a band around the value
        const half = Math.abs(hi) > 0 ? Math.abs(hi) * 0.1 : 0.5;
        hi += half; lo -= half;
      }
      const pad = (hi - lo) * 0.08;
      lo -= pad; hi += pad;
      const yPix = (v) => T + rows - ((v - lo) / (hi - lo)) * rows; // device pixels
      const gridRows = [];
      for (let i = 0; i <= 4; i++) {
        const v = lo + ((hi - lo) * i) / 4, row = Math.round(yPix(v));
        gridRows.push([v, row]);
        if (row >= 0 && row < H) px.fill(GRID, row * W + L, row * W + L + cols);
      }
      const half = 0.75 * ratio;
      for (const s of this.list) {
        const mins = s.colMin, maxs = s.colMax, colour = s.pixel, dashed = s.dashed;
        const bar = (x, a, b) => {
          if (dashed && Math.floor(x / ratio) % 8 >= 5) return;
          let y0 = Math.floor(yPix(b) - half), y1 = Math.ceil(yPix(a) + half) - 1;
          if (y1 <= y0) y1 = y0 + 1;
          if (y0 < 0) y0 = 0;
          if (y1 > H - 1) y1 = H - 1;
          for (let row = y0, i = y0 * W + L + x; row <= y1; row++, i += W) px[i] = colour;
        };
        let prev = NaN, prevX = -1;
        const gap = GAP_COLUMNS * ratio;
        for (let x = 0; x < cols; x++) {
          if (mins[x] === Infinity) continue;
          const mid = (mins[x] + maxs[x]) / 2;
          let a = mins[x], b = maxs[x];
          if (prevX >= 0 && x - prevX <= gap) {
            // columns without a sample between two samples: joined by a straight line
            for (let k = prevX + 1; k < x; k++) {
              const v = prev + ((mid - prev) * (k - prevX)) / (x - prevX);
              bar(k, v, v);
            }
            if (prev < a) a = prev;
            if (prev > b) b = prev;
          }
          bar(x, a, b);
          prev = mid; prevX = x;
        }
      }
      g.putImageData(this.image, 0, 0);
      // text over the pixels, in CSS pixels
      g.setTransform(ratio, 0, 0, ratio, 0, 0);
      g.fillStyle = '#555';
      g.font = '11px sans-serif';
      const digits = labelDigits(hi - lo);
      for (const [v, row] of gridRows) {
        const text = v.toFixed(digits);
        g.fillText(/^-0\.?0*$/.test(text) ? text.slice(1) : text, 2, row / ratio + 4);
      }
      const w = cols / ratio;
      g.fillText(`-${span >= 120 ? (span / 60).toFixed(0) + ' min' : span.toFixed(0) + ' s'}`,
        left, height - 4);
      g.fillText('now', left + w - 22, height - 4);
      g.fillStyle = '#222'; g.font = 'bold 12px sans-serif';
      const heading = `${this.title}${this.unit ? ' (' + this.unit + ')' : ''}`;
      g.fillText(heading, left, 13);
      let legend = left + g.measureText(heading).width + 16;
      g.font = '11px sans-serif';
      for (const s of this.list) {
        g.fillStyle = s.colour;
        g.fillText(s.label, legend, 13);
        legend += g.measureText(s.label).width + 14;
      }
      this.draws++;
      this.timing = { buckets_ms: tBuckets - tStart, paint_ms: performance.now() - tBuckets };
    }
  }

  // A strip of coloured segments: the mode over time.
  class Timeline {
    constructor(canvas, colours) {
      this.canvas = canvas;
      this.context = canvas.getContext('2d', { alpha: false });
      this.colours = colours;
      this.segments = []; // [t_start, name]
      this.draws = 0;
    }
    push(t, name) {
      const last = this.segments[this.segments.length - 1];
      if (!last || last[1] !== name) this.segments.push([t, name]);
      if (this.segments.length > 5000) this.segments.shift();
    }
    draw(now, span) {
      const c = this.canvas;
      const ratio = window.devicePixelRatio || 1;
      const width = c.clientWidth, height = c.clientHeight;
      if (c.width !== Math.round(width * ratio)) c.width = Math.round(width * ratio);
      if (c.height !== Math.round(height * ratio)) c.height = Math.round(height * ratio);
      const g = this.context;
      g.setTransform(ratio, 0, 0, ratio, 0, 0);
      g.fillStyle = '#fff';
      g.fillRect(0, 0, width, height);
      const left = 56, w = width - left - 8, t0 = now - span;
      g.fillStyle = '#222'; g.font = 'bold 12px sans-serif';
      g.fillText('mode', 4, 13);
      g.font = '11px sans-serif';
      for (let i = 0; i < this.segments.length; i++) {
        const [start, name] = this.segments[i];
        const end = i + 1 < this.segments.length ? this.segments[i + 1][0] : now;
        if (end < t0) continue;
        const x0 = left + (Math.max(start, t0) - t0) / span * w;
        const x1 = left + (end - t0) / span * w;
        g.fillStyle = this.colours[name] || '#999';
        g.fillRect(x0, 18, Math.max(1, x1 - x0), height - 22);
        if (x1 - x0 > 40) {
          g.fillStyle = '#fff';
          g.fillText(name, x0 + 3, 18 + (height - 22) / 2 + 4);
        }
      }
      this.draws++;
    }
  }

  window.LivePlot = LivePlot;
  window.LiveTimeline = Timeline;
})();
