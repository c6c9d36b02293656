// Practice mode: the page's sticks, sent to the master (POST /input, 50 a second), and the grasp
// felt back: rumble on pads that have it, the T_r gauge, a sound at the noticeable torque, and
// each grasp's score. The input source is a gamepad (Gamepad API), else the keyboard, or in
// tests a script: window.teleforceInput.use(t => ({y_m: [...], enable, estop})).
// The page stops sending when the tab is hidden; the master drops the enable when input stops.
(function () {
  const $ = id => document.getElementById(id);
  const DEAD = 0.08;
  const KEYS = { KeyL: [0, 1], KeyJ: [0, -1], KeyA: [1, 1], KeyD: [1, -1], KeyI: [2, 1], KeyK: [2, -1],
                 KeyW: [3, 1], KeyS: [3, -1] };  // axis (glove, swing, boom, arm), direction
  const dz = v => (Math.abs(v || 0) < DEAD ? 0 : Math.max(-1, Math.min(1, v)));
  const held = new Set();
  const state = { seq: 0, estop: false, stopped: false, sentStop: false, script: null, t0: performance.now(),
                  rumble: 0, t_r: 0, stoppedAt: null, rumbleRequests: 0, cues: 0, above: false, lastSource: "none", refused: 0 };
  let audio = null;

  function sample() {
    const t = (performance.now() - state.t0) / 1000;
    if (state.script) return { ...state.script(t), source: "script" };
    const pads = navigator.getGamepads ? [...navigator.getGamepads()].filter(p => p && p.connected) : [];
    if (pads.length) {
      const p = pads[0], b = i => !!(p.buttons[i] && p.buttons[i].pressed);
      if (b(1)) state.estop = true;
      // right stick: glove (x, right closes) and boom (y, up raises); left stick: swing (x) and arm (y)
      return { source: "gamepad", y_m: [dz(p.axes[2]), dz(-p.axes[0]), dz(-p.axes[3]), dz(-p.axes[1])],
               enable: b(4), estop: state.estop };
    }
    const y = [0, 0, 0, 0];
    for (const code of held) if (KEYS[code]) y[KEYS[code][0]] += 0.5 * KEYS[code][1];
    return { source: "keyboard", y_m: y.map(v => Math.max(-1, Math.min(1, v))), enable: held.has("Space"),
             estop: state.estop };
  }

  function post(msg) {
    fetch("/input", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(msg) })
      .then(r => { if (!r.ok) state.refused += 1; }).catch(() => {});
  }

  function send() {
    const object = $("practice-object").value;
    if (state.stopped || document.visibilityState === "hidden") {
      if (!state.sentStop && !state.stopped) {  // hidden: say so at once (stopped input just goes silent)
        post({ seq: ++state.seq, y_m: [0, 0, 0, 0], enable: false, estop: state.estop, source: "stopped", object });
      }
      state.sentStop = true;
      return;
    }
    state.sentStop = false;
    const s = sample();
    state.lastSource = s.source;
    post({ seq: ++state.seq, y_m: s.y_m.map(Number), enable: !!s.enable, estop: !!s.estop, source: s.source, object });
  }

  function cue() {
    state.cues += 1;
    try {
      audio = audio || new AudioContext();
      if (audio.state !== "running") return;  // browsers start sound only after a key or button
      const osc = audio.createOscillator(), gain = audio.createGain();
      osc.frequency.value = 880; gain.gain.value = 0.15;
      osc.connect(gain).connect(audio.destination);
      osc.start(); osc.stop(audio.currentTime + 0.08);
    } catch (e) { /* no audio on this page: the gauge and the rumble remain */ }
  }

  // Each snapshot: the rumble the torque asks for (0 below T_s, then from 0.25 up to 1 at |T_r| = 1).
  function feel(snap) {
    const p = snap.practice;
    if (!p) return;
    window.lastPractice = p;
    const ts = p.t_s, tr = snap.reaction ? Math.abs(snap.reaction.t_r[0]) : 0;
    const strength = tr >= ts ? Math.min(1, 0.25 + 0.75 * (tr - ts) / (1 - ts)) : 0;
    state.rumble = strength;
    state.t_r = tr;
    if (tr >= ts && !state.above) cue();
    state.above = tr >= ts;
    const pads = navigator.getGamepads ? [...navigator.getGamepads()].filter(x => x && x.connected) : [];
    if (strength > 0) {
      state.rumbleRequests += 1;
      for (const pad of pads) {
        if (pad.vibrationActuator) {
          pad.vibrationActuator.playEffect("dual-rumble", { startDelay: 0, duration: 120,
            weakMagnitude: strength, strongMagnitude: strength }).catch(() => {});
        }
      }
    }
    const i = p.input;
    $("practice-input").textContent = i.live ? `${i.source}, live` :
      (state.stopped || document.visibilityState === "hidden" ? "input stopped: the enable is dropped" : "no input");
    $("practice-hint").textContent = i.need_reenable ? "release the enabling device and press it again, sticks at centre" :
      i.awaits_centre ? "bring the sticks to centre, enable held" : (i.alarm ? `link: ${i.alarm}` : "");
    $("practice-rumble").textContent = strength.toFixed(2);
    $("practice-rumble-bar").style.width = `${100 * strength}%`;
    const rows = p.scores.slice().reverse().map(s => `<tr><td>${s.object}</td><td>${s.control}</td>` +
      `<td>${s.felt ? `${s.felt_closing_mm.toFixed(1)} mm, ${s.felt_force_kn.toFixed(2)} kN` : "not felt"}</td>` +
      `<td>${s.stopped_compression_mm.toFixed(1)} mm</td><td>${s.k_tm}</td><td>${s.object_class}</td></tr>`);
    $("practice-scores").innerHTML = rows.join("");
    $("practice-count").textContent = p.scores.length;
    document.body.dataset.scores = p.scores.length;
  }

  window.teleforceInput = {
    use(script) { state.script = script; state.t0 = performance.now(); state.stopped = false; },
    stop() { state.stopped = true; state.stoppedAt = Date.now(); },  // as a closed socket or a gone page: silence
    resume() { state.stopped = false; },
    releaseEstop() { state.estop = false; },
    read() { return { rumble: state.rumble, t_r: state.t_r, rumbleRequests: state.rumbleRequests, cues: state.cues,
                      source: state.lastSource, sent: state.seq, stoppedAt: state.stoppedAt, refused: state.refused, estop: state.estop }; },
  };

  window.startPractice = function () {
    $("practice").hidden = false;
    window.addEventListener("keydown", e => {
      if (e.code === "Escape") state.estop = true;
      if (e.code === "Space" || KEYS[e.code]) e.preventDefault();
      held.add(e.code);
      if (audio && audio.state === "suspended") audio.resume();
    });
    window.addEventListener("keyup", e => held.delete(e.code));
    window.addEventListener("blur", () => held.clear());  // keys released while away would stick
    $("release").addEventListener("click", () => { state.estop = false; });
    window.addEventListener("teleforce-snapshot", e => feel(e.detail));
    // Hidden or leaving: say so at once (a background tab's timers run once a second at most).
    const away = () => {
      const msg = { seq: ++state.seq, y_m: [0, 0, 0, 0], enable: false, estop: state.estop, source: "stopped",
                    object: $("practice-object").value };
      navigator.sendBeacon("/input", JSON.stringify(msg));
      state.sentStop = true;
      state.stoppedAt = Date.now();
    };
    document.addEventListener("visibilitychange", () => { if (document.visibilityState === "hidden") away(); });
    window.addEventListener("pagehide", away);
    setInterval(send, 20);
  };
})();
