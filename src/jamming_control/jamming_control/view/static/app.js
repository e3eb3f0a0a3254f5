// The operator page: live data from the Foxglove bridge (WebSocket, Foxglove protocol v1,
// CDR decoded with cdr.js against the schema the bridge advertises), commands through the
// page's own server (`jamming view`, which calls the stack's actions and services exactly as
// the jamming CLI does). "disconnected" is shown when the bridge connection is lost or the
// stack's heartbeat (/jamming/heartbeat, 10 Hz) has not arrived for STALE_S seconds.
(function () {
  'use strict';
  const STALE_S = 1.0;
  const RENDER_PERIOD_MS = 80; // 12.5 Hz: above the 10 Hz target, no more CPU than needed
  const SUBPROTOCOL = 'foxglove.sdk.v1';
  const TOPICS = ['/grasper_state', '/jamming/heartbeat', '/diagnostics'];
  const MODE_COLOURS = {
    STARTING: '#888', SOFT: '#4a90d9', JAMMING: '#7b68ee', JAMMED: '#483d8b',
    UNJAMMING: '#6a9fb5', LOCKING: '#2e8b57', LOCKED: '#006400', UNLOCKING: '#66cdaa',
    PINCHING: '#d2691e', WRAPPING: '#cd853f', GRASP_HOLD: '#8b4513', RELEASING: '#daa520',
    HOLD: '#b8860b', FAULT: '#c00', ESTOP: '#800',
  };
  const REGIMES = ['unjammed', 'pre-slip', 'transition', 'full slip'];

  const $ = (id) => document.getElementById(id);
  // Set text / HTML / class only when it changes: a DOM write costs a relayout and repaint.
  function setText(id, text) { const e = $(id); if (e.textContent !== text) e.textContent = text; }
  function setHtml(id, html) {
    const e = $(id);
    if (e.dataset.html !== html) { e.innerHTML = html; e.dataset.html = html; }
  }
  function setClass(id, name) { const e = $(id); if (e.className !== name) e.className = name; }
  const state = {
    ws: null, channels: {}, subscriptions: {}, decoders: {}, nextId: 1,
    lastHeartbeat: 0, lastState: null, connected: false, reason: 'connecting',
    config: null, span: 120, messages: 0, command: null, frames: 0,
  };
  const plots = {};
  let timeline = null;

  function now() { return Date.now() / 1000; }

  // ------------------------------------------------------------------ the bridge connection
  function connect() {
    const url = state.config.bridge_url.replace('HOST', window.location.hostname);
    let ws;
    try {
      ws = new WebSocket(url, [SUBPROTOCOL]);
    } catch (error) {
      setTimeout(connect, 1000);
      return;
    }
    ws.binaryType = 'arraybuffer';
    state.ws = ws;
    state.channels = {}; state.subscriptions = {};
    ws.onclose = () => {
      state.ws = null;
      state.reason = `no connection to the bridge at ${url}`;
      state.lastHeartbeat = 0;
      setTimeout(connect, 1000);
    };
    ws.onerror = () => {};
    ws.onmessage = (event) => {
      if (typeof event.data === 'string') onJson(JSON.parse(event.data));
      else onBinary(new Uint8Array(event.data));
    };
  }

  function onJson(message) {
    if (message.op === 'advertise') {
      for (const channel of message.channels) {
        state.channels[channel.id] = channel;
        if (TOPICS.includes(channel.topic) && channel.encoding === 'cdr') {
          try {
            state.decoders[channel.id] = RosCdr.decoderFor(channel.schemaName, channel.schema);
          } catch (error) {
            console.error(`cannot decode ${channel.topic}: ${error}`);
            continue;
          }
          const id = state.nextId++;
          state.subscriptions[id] = channel;
          state.ws.send(JSON.stringify({ op: 'subscribe',
            subscriptions: [{ id, channelId: channel.id }] }));
        }
      }
    } else if (message.op === 'unadvertise') {
      for (const id of message.channelIds) {
        delete state.channels[id];
      }
    } else if (message.op === 'status' && message.level >= 2) {
      console.warn(`bridge: ${message.message}`);
    }
  }

  function onBinary(bytes) {
    if (bytes[0] !== 0x01) return; // only Message Data
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    const subscription = view.getUint32(1, true);
    const channel = state.subscriptions[subscription];
    if (!channel) return;
    const decode = state.decoders[channel.id];
    let message;
    try {
      message = decode(bytes.subarray(13));
    } catch (error) {
      console.error(`cannot decode a message on ${channel.topic}: ${error}`);
      return;
    }
    state.messages++;
    if (channel.topic === '/jamming/heartbeat') state.lastHeartbeat = now();
    else if (channel.topic === '/grasper_state') onGrasperState(message);
    else if (channel.topic === '/diagnostics') onDiagnostics(message);
  }

  // ------------------------------------------------------------------ data
  function stampOf(header) {
    const t = header.stamp.sec + header.stamp.nanosec * 1e-9;
    return t > 1e9 ? t : now();
  }

  function onGrasperState(msg) {
    const t = stampOf(msg.header);
    state.lastState = msg;
    for (const line of msg.lines) {
      plots.pressure.series(`${line.name}.measured`, `${line.name}`, colourOf(line.name));
      plots.pressure.series(`${line.name}.setpoint`, `${line.name} set`, colourOf(line.name),
        true);
      if (line.valid) plots.pressure.push(`${line.name}.measured`, t, line.measured_pa);
      plots.pressure.push(`${line.name}.setpoint`, t, line.setpoint_pa);
    }
    for (const finger of msg.fingers) {
      plots.tension.series(finger.name, finger.name, colourOf(finger.name));
      plots.tension.push(finger.name, t, finger.cable_tension_n);
      plots.travel.series(finger.name, finger.name, colourOf(finger.name));
      plots.travel.push(finger.name, t, finger.cable_travel_m);
      plots.stiffness.series(finger.name, finger.name, colourOf(finger.name));
      plots.stiffness.push(finger.name, t, finger.predicted_bending_stiffness_nm2);
    }
    timeline.push(t, msg.mode_name);
  }

  function onDiagnostics(msg) {
    const rows = msg.status.map((s) => {
      const level = ['OK', 'WARN', 'ERROR', 'STALE'][s.level] || String(s.level);
      return `<tr class="level-${level}"><td>${escape(s.name)}</td><td>${level}</td>` +
        `<td>${escape(s.message)}</td></tr>`;
    });
    for (const s of msg.status) diagnostics[s.name] = rows.shift();
    setHtml('diagnostics', Object.keys(diagnostics).sort().map((k) => diagnostics[k]).join(''));
  }
  const diagnostics = {};

  const colours = {};
  const PALETTE = ['#1f77b4', '#d62728', '#2ca02c', '#ff7f0e', '#9467bd', '#8c564b'];
  function colourOf(name) {
    if (!colours[name]) colours[name] = PALETTE[Object.keys(colours).length % PALETTE.length];
    return colours[name];
  }

  function escape(text) {
    return String(text).replace(/[&<>"]/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;',
      '"': '&quot;' })[c]);
  }

  // ------------------------------------------------------------------ rendering
  function render() {
    const t = now();
    const fresh = state.ws && state.lastHeartbeat && t - state.lastHeartbeat <= STALE_S;
    const advertised = Object.values(state.channels)
      .some((c) => c.topic === '/jamming/heartbeat');
    if (state.ws && !fresh) {
      if (state.lastHeartbeat) {
        state.reason = `the stack is not answering (no heartbeat for ${(t - state.lastHeartbeat)
          .toFixed(1)} s${advertised ? '' : ', /jamming/heartbeat is gone from the graph'})`;
      } else {
        state.reason = advertised ? 'waiting for the stack\'s heartbeat' :
          'the stack is not running (no /jamming/heartbeat on the bridge)';
      }
    }
    state.connected = !!fresh;
    setText('connection', fresh ? 'connected' : `disconnected: ${state.reason}`);
    setClass('connection', fresh ? 'connected' : 'disconnected');
    if (document.body.classList.contains('stale') === !!fresh) {
      document.body.classList.toggle('stale', !fresh);
    }
    const msg = state.lastState;
    if (msg) {
      setText('mode', fresh ? msg.mode_name : `${msg.mode_name} (last known)`);
      const colour = MODE_COLOURS[msg.mode_name] || '#222';
      if ($('mode').dataset.colour !== colour) {
        $('mode').style.color = colour;
        $('mode').dataset.colour = colour;
      }
      setText('behaviour', msg.active_behaviour ?
        `${msg.active_behaviour}: ${msg.phase}` : 'no behaviour running');
      setText('fault', msg.fault ? `fault: ${msg.fault}` : 'no fault');
      setClass('fault', msg.fault ? 'fault' : 'nofault');
      setHtml('stiffness', msg.fingers.map((f) =>
        `<tr><td>${escape(f.name)}</td><td class="big">${f.predicted_bending_stiffness_nm2
          .toPrecision(3)}</td><td>${f.predicted_tip_stiffness_n_m.toPrecision(3)}</td>` +
        `<td>${f.jammed ? 'jammed' : 'soft'}</td><td>${REGIMES[f.slip_regime] || '?'}</td>` +
        `<td>${(f.vacuum_pa / 1000).toFixed(1)} kPa</td></tr>`).join(''));
    }
    for (const plot of Object.values(plots)) plot.draw(t, state.span);
    timeline.draw(t, state.span);
    if (++state.frames % 10 === 0) {
      setText('stats', `${state.messages} messages; ` +
        `${Object.values(plots).reduce((n, p) => n + p.points(), 0)} points kept`);
    }
  }

  // ------------------------------------------------------------------ commands
  async function run(name) {
    $('command').className = 'running';
    $('command').textContent = `${name}: sending...`;
    let record;
    try {
      const reply = await fetch(`/api/command/${name}`,
        { method: 'POST', headers: { 'X-Jamming-View': '1' } });
      record = await reply.json();
      if (!reply.ok) throw new Error(record.error || reply.statusText);
    } catch (error) {
      $('command').className = 'failed';
      $('command').textContent = `${name}: could not reach the page server: ${error.message}`;
      return;
    }
    state.command = record.id;
    poll(record.id);
  }

  async function poll(id) {
    if (state.command !== id) return;
    let record;
    try {
      record = await (await fetch(`/api/command/${id}`)).json();
    } catch (error) {
      setTimeout(() => poll(id), 500);
      return;
    }
    showCommand(record);
    if (record.state === 'running') setTimeout(() => poll(id), 200);
  }

  function showCommand(r) {
    const el = $('command');
    el.className = r.state;
    el.dataset.state = r.state;
    el.dataset.command = r.command;
    const fb = r.feedback || {};
    let text = `${r.command}: ${r.state} (${r.seconds.toFixed(1)} s)`;
    if (r.state === 'running' && fb.phase) {
      text += ` - phase ${fb.phase}${fb.note ? ', ' + fb.note : ''}`;
    }
    if (r.message) text += ` - ${r.message}`;
    if (r.result && r.result.final_mode) text += ` [left in ${r.result.final_mode}]`;
    el.textContent = text;
  }

  // ------------------------------------------------------------------ start
  async function start() {
    state.config = await (await fetch('/api/config')).json();
    plots.pressure = new LivePlot($('plot-pressure'),
      { title: 'line pressures, solid measured, dashed setpoint', unit: 'kPa gauge',
        scale: 0.001 });
    plots.tension = new LivePlot($('plot-tension'), { title: 'cable tensions', unit: 'N' });
    plots.travel = new LivePlot($('plot-travel'), { title: 'cable travel', unit: 'mm',
      scale: 1000 });
    plots.stiffness = new LivePlot($('plot-stiffness'),
      { title: 'predicted bending stiffness E I (model)', unit: 'N m^2' });
    timeline = new LiveTimeline($('plot-mode'), MODE_COLOURS);
    for (const button of document.querySelectorAll('button[data-command]')) {
      button.addEventListener('click', () => run(button.dataset.command));
    }
    for (const button of document.querySelectorAll('button[data-span]')) {
      button.addEventListener('click', () => { state.span = Number(button.dataset.span); });
    }
    connect();
    // A tick every RENDER_PERIOD_MS asks for one draw in the next animation frame: drawn in
    // step with the compositor, never two queued, and none while the page is hidden.
    let pending = false;
    setInterval(() => {
      if (pending) return;
      pending = true;
      requestAnimationFrame(() => { pending = false; render(); });
    }, RENDER_PERIOD_MS);
  }

  // For tests and the benchmark: fill the plots with `seconds` of 10 Hz history.
  function injectHistory(seconds) {
    const t1 = now(), lines = ['finger_left', 'finger_right', 'lock', 'actuator'];
    for (let k = seconds * 10; k > 0; k--) {
      const t = t1 - k / 10;
      for (const [i, name] of lines.entries()) {
        plots.pressure.series(`${name}.measured`, name, colourOf(name));
        plots.pressure.series(`${name}.setpoint`, `${name} set`, colourOf(name), true);
        plots.pressure.push(`${name}.measured`, t, -80000 * Math.sin(t / 7 + i));
        plots.pressure.push(`${name}.setpoint`, t, -85000);
      }
      for (const [i, name] of ['left', 'right'].entries()) {
        for (const p of ['tension', 'travel', 'stiffness']) plots[p].series(name, name);
        plots.tension.push(name, t, 10 + 5 * Math.sin(t + i));
        plots.travel.push(name, t, 0.01 * Math.sin(t / 3 + i));
        plots.stiffness.push(name, t, 0.006);
      }
      timeline.push(t, ['SOFT', 'JAMMING', 'JAMMED', 'PINCHING', 'GRASP_HOLD'][
        Math.floor(t / 20) % 5]);
    }
  }

  window.jammingView = { state, plots, injectHistory, draws: () => timeline.draws };
  window.addEventListener('load', start);
})();
