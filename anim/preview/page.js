// The preview page: shows the renderer's frames, scrubs, plays, orbits, shows pixel chains.
// Plain script, no build step.  Every request carries the page's token (docs/preview.md).
"use strict";

(() => {
  const token = new URLSearchParams(location.search).get("token") || "";
  const $ = (id) => document.getElementById(id);
  const canvas = $("frame"), slider = $("slider"), playButton = $("play");
  const context = canvas.getContext("2d");
  const DRAG_DEGREES = 0.4;     // orbit degrees per pixel dragged
  const DRAG_THRESHOLD = 3;     // pixels a press may move and still be a click
  const WHEEL_RATE = 0.001;     // dolly factor exp(rate * wheel delta)
  const DOLLY = [0.05, 20];
  const HISTORY = 2000;

  // what the page shows, for people with devtools and for the tests
  const preview = window.preview = {
    state: null,     // the last "state" event: the scene, the error
    shown: null,     // the frame on screen: {k, version, url, info}
    history: [],     // each frame shown: {k, version, t (ms since the epoch), ms}
    chain: null,     // the last chain's text
    compiling: null, // the last "compiling" event
    want: {k: 0, yaw: 0, pitch: 0, dolly: 1},
    frameCount: () => (preview.state ? preview.state.frame_count : 1),
    setFrame: (k) => setFrame(k),
  };
  const want = preview.want;
  let inflight = false, again = false, playing = false, lastStep = 0, noticeTimer = 0;

  function url(path, params) {
    return path + "?" + new URLSearchParams({token, ...params}).toString();
  }

  function view() {
    return {k: want.k, yaw: want.yaw, pitch: want.pitch, dolly: want.dolly};
  }

  // -- frames: one request in flight; the newest wish is asked next ----------------------
  async function request() {
    if (inflight) { again = true; return; }
    inflight = true;
    again = false;
    const asked = view();
    try {
      // against the frame on the canvas: the answer is the rectangle that differs from it
      const base = preview.shown ? {base: preview.shown.info.id} : {};
      const r = await fetch(url("/frame", {...asked, ...base}), {cache: "no-store"});
      if (!r.ok) {
        showError(await r.text());
        playing && togglePlay();
      } else {
        await show(JSON.parse(r.headers.get("X-Preview-Frame")), await r.blob(), asked);
      }
    } catch (e) {
      $("connection").textContent = "no answer from the preview (stopped?)";
    }
    inflight = false;
    if (again) request();
    else if (playing) schedulePlay();
  }

  // a reload's frame comes with its event, as the rectangle that differs from the frame on
  // the canvas: shown at once when nothing else is asked meanwhile, else asked for again
  async function pushed(info) {
    const asked = view();
    const same = preview.shown && info.base === preview.shown.info.id && info.frame === asked.k
      && info.orbit.yaw === asked.yaw && info.orbit.pitch === asked.pitch && info.orbit.dolly === asked.dolly;
    if (inflight || !same || !info.png) { request(); return; }
    inflight = true;
    try {
      const bytes = Uint8Array.from(atob(info.png), (c) => c.charCodeAt(0));
      await show(info, new Blob([bytes], {type: "image/png"}), asked);
    } catch (e) {
      again = true;
    }
    inflight = false;
    if (again) request();
  }

  async function show(info, blob, asked) {
    // decoded off the main thread, then drawn: quicker than an <img> for a new frame each time
    const bitmap = await createImageBitmap(blob);
    if (info.patch) {
      context.drawImage(bitmap, info.patch[0], info.patch[1]);
    } else {
      if (canvas.width !== bitmap.width || canvas.height !== bitmap.height) {
        canvas.width = bitmap.width;
        canvas.height = bitmap.height;
        fitImage();
      }
      context.drawImage(bitmap, 0, 0);
    }
    bitmap.close();
    canvas.hidden = false;
    $("placeholder").hidden = true;
    delete info.png;
    // the whole frame's PNG is at url (without base)
    preview.shown = {k: info.frame, version: info.version, url: url("/frame", asked), info};
    preview.history.push({k: info.frame, version: info.version,
                          t: performance.timeOrigin + performance.now(), ms: info.ms});
    if (preview.history.length > HISTORY) preview.history.splice(0, HISTORY / 2);
    showStats(info);
    document.dispatchEvent(new CustomEvent("preview:shown", {detail: preview.shown}));  // for tools
    if (preview.compiling && !preview.compiling.active) hideNoticeSoon();
  }

  function fitImage() {
    // small frames are shown at an integer zoom, pixels square
    const w = canvas.width, zoom = Math.max(1, Math.floor(480 / Math.max(1, w)));
    canvas.style.width = (w * zoom) + "px";
  }

  function setFrame(k) {
    const count = preview.frameCount();
    want.k = Math.max(0, Math.min(count - 1, k | 0));
    slider.value = String(want.k);
    request();
  }

  function showStats(info) {
    const count = info.frame_count;
    $("frameno").textContent = `frame ${info.frame} / ${count - 1}`;
    const names = info.retessellated.length ? ` (${info.retessellated.join(", ")})` : "";
    const parts = [
      `t = ${info.time.toFixed(3)} s`,
      `${info.ms.toFixed(1)} ms`,
      `${info.points.toLocaleString("en")} points`,
      `${info.surfaces_retessellated} surface${info.surfaces_retessellated === 1 ? "" : "s"} re-tessellated${names}`,
      `${info.tiles_retraced} tile${info.tiles_retraced === 1 ? "" : "s"} re-traced`,
    ];
    if (info.rebuilt) parts.push("store rebuilt");
    $("stats").textContent = parts.join("  \u00b7  ");
  }

  function showError(text) {
    const box = $("error");
    box.textContent = text ? text.trim() : "";
    box.hidden = !text;
  }

  // -- server push ---------------------------------------------------------------------
  function onState(s) {
    const first = preview.state === null;
    preview.state = s;
    slider.max = String(Math.max(0, s.frame_count - 1));
    slider.disabled = s.frame_count <= 1;
    $("name").textContent = s.name || "discrete-refraction preview";
    $("source").textContent = `${s.source} \u00b7 ${s.width}x${s.height} \u00b7 ${s.frame_count} frame${s.frame_count === 1 ? "" : "s"} at ${s.fps} fps`;
    showError(s.error);
    if (want.k > s.frame_count - 1) setFrame(s.frame_count - 1);
    if (s.compiling && s.compiling.compiled) onCompiling(s.compiling);
    if (first) request();
  }

  function onCompiling(c) {
    preview.compiling = c;
    const box = $("notice");
    if (c.active) {
      clearTimeout(noticeTimer);
      box.textContent = `compiling kernels (first run only) ${Math.round(c.seconds)} s`;
      box.hidden = false;
    } else if (c.compiled && !box.hidden) {
      box.textContent = `compiled kernels in ${Math.round(c.seconds)} s (cached for later runs)`;
      if (preview.shown) hideNoticeSoon();
    }
  }

  function hideNoticeSoon() {
    clearTimeout(noticeTimer);
    noticeTimer = setTimeout(() => { $("notice").hidden = true; }, 4000);
  }

  const events = new EventSource(url("/events", {}));
  events.addEventListener("state", (e) => onState(JSON.parse(e.data)));
  events.addEventListener("frame", (e) => pushed(JSON.parse(e.data)));  // a reload's frame
  events.addEventListener("compiling", (e) => onCompiling(JSON.parse(e.data)));
  events.onopen = () => { $("connection").textContent = ""; };
  events.onerror = () => { $("connection").textContent = "reconnecting to the preview\u2026"; };

  // -- play, pause, step -----------------------------------------------------------------
  function togglePlay() {
    playing = !playing;
    playButton.textContent = playing ? "pause" : "play";
    if (playing) { lastStep = performance.now(); step(); }
  }

  function schedulePlay() {
    const period = 1000 / ((preview.state && preview.state.fps) || 24);
    setTimeout(step, Math.max(0, lastStep + period - performance.now()));
  }

  function step() {
    if (!playing || inflight) return;
    lastStep = performance.now();
    setFrame((want.k + 1) % preview.frameCount());
  }

  function stepBy(d) {
    if (playing) togglePlay();
    setFrame(want.k + d);
  }

  playButton.addEventListener("click", togglePlay);
  $("prev").addEventListener("click", () => stepBy(-1));
  $("next").addEventListener("click", () => stepBy(1));
  slider.addEventListener("input", () => setFrame(Number(slider.value)));
  document.addEventListener("keydown", (e) => {
    if (e.altKey || e.ctrlKey || e.metaKey) return;
    if (e.key === " ") { e.preventDefault(); togglePlay(); }
    else if (e.key === "ArrowLeft") { e.preventDefault(); stepBy(-1); }
    else if (e.key === "ArrowRight") { e.preventDefault(); stepBy(1); }
  });

  // -- camera: drag orbits, wheel dollies, reset -----------------------------------------
  let press = null;
  canvas.addEventListener("pointerdown", (e) => {
    if (e.button !== 0) return;
    press = {x: e.clientX, y: e.clientY, yaw: want.yaw, pitch: want.pitch, moved: false};
    canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointermove", (e) => {
    if (!press) return;
    const dx = e.clientX - press.x, dy = e.clientY - press.y;
    if (!press.moved && Math.abs(dx) + Math.abs(dy) <= DRAG_THRESHOLD) return;
    press.moved = true;
    want.yaw = press.yaw - dx * DRAG_DEGREES;
    want.pitch = Math.max(-180, Math.min(180, press.pitch + dy * DRAG_DEGREES));
    request();
  });
  canvas.addEventListener("pointerup", (e) => {
    if (!press) return;
    const click = !press.moved;
    press = null;
    if (click) showChain(e);
  });
  canvas.addEventListener("pointercancel", () => { press = null; });
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    want.dolly = Math.max(DOLLY[0], Math.min(DOLLY[1], want.dolly * Math.exp(e.deltaY * WHEEL_RATE)));
    request();
  }, {passive: false});
  $("reset").addEventListener("click", () => {
    want.yaw = 0; want.pitch = 0; want.dolly = 1;
    request();
  });

  // -- a pixel's refraction chain --------------------------------------------------------
  async function showChain(e) {
    const rect = canvas.getBoundingClientRect();
    const x = Math.floor((e.clientX - rect.left) * canvas.width / rect.width);
    const y = Math.floor((e.clientY - rect.top) * canvas.height / rect.height);
    const box = $("chain");
    try {
      // the chain of the frame on screen (not of one still on its way)
      const shown = preview.shown ? {k: preview.shown.k, ...preview.shown.info.orbit} : view();
      const r = await fetch(url("/chain", {...shown, x, y}), {cache: "no-store"});
      preview.chain = (await r.text()).replace(/\n$/, "");  // the server ends its text with a newline
    } catch (err) {
      preview.chain = "no answer from the preview (stopped?)";
    }
    box.textContent = preview.chain;
    box.hidden = false;
  }
})();
