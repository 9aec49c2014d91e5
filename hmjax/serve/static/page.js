// The page of `hmjax serve`: speak a text over WS /v1/speak-stream, play the audio with
// Web Audio as it arrives, and turn a procedural three.js head with the streamed frames,
// in step with the audio clock.
//
// Angles follow hmjax (hmjax/data/formats/bvh.py, hmjax/render/head.py): (pitch, yaw, roll)
// degrees, R = Rz(roll) Ry(yaw) Rx(pitch) about the top of the neck, in a frame with y up,
// z out of the face and x to the head's own left. three.js's frame is the same (y up, the
// camera on +z looks at the face, so the head's left is the viewer's right) and its Euler
// order "ZYX" is the matrix Rz Ry Rx, so the bone takes the angles as they are.
import {
  ACESFilmicToneMapping,
  CapsuleGeometry,
  Color,
  CylinderGeometry,
  DirectionalLight,
  Euler,
  Group,
  HemisphereLight,
  LatheGeometry,
  MathUtils,
  Mesh,
  MeshStandardMaterial,
  Object3D,
  PCFShadowMap,
  PerspectiveCamera,
  Scene,
  SphereGeometry,
  SRGBColorSpace,
  TorusGeometry,
  Vector2,
  Vector3,
  WebGLRenderer,
} from "./vendor/three.min.js";

const SAFETY_S = 0.15; // audio starts this long after the first chunk arrives
const EASE_S = 0.5; // back to neutral after the last frame
const PLOT_SPAN_S = 4.0;
const PLOT_AHEAD_S = 0.5; // received but not yet played: drawn faint, right of "now"
const PIVOT = new Vector3(0, -0.78, -0.12); // hmjax/render/head.py: the top of the neck
const DEG = Math.PI / 180;

const $ = (id) => document.getElementById(id);
const ui = {
  status: $("status"),
  statusText: $("status-text"),
  detail: $("detail"),
  form: $("speak-form"),
  text: $("text"),
  voice: $("voice"),
  expr: $("expr"),
  exprValue: $("expr-value"),
  speak: $("speak"),
  head: $("head"),
  plot: $("plot"),
  readout: [$("v-pitch"), $("v-yaw"), $("v-roll")],
};
const token = new URLSearchParams(location.search).get("token");
const withToken = (path) => (token ? `${path}?token=${encodeURIComponent(token)}` : path);

// ---------------------------------------------------------------------------------------
// The head
// ---------------------------------------------------------------------------------------

const renderer = new WebGLRenderer({ canvas: ui.head, antialias: true, alpha: true });
const maxPixelRatio = Math.min(window.devicePixelRatio || 1, 2);
// On a slow machine (software WebGL) the canvas renders at fewer pixels to keep the head
// moving smoothly; ?quality=high keeps the full resolution.
const adaptive = new URLSearchParams(location.search).get("quality") !== "high";
let resolution = 1;
renderer.setPixelRatio(maxPixelRatio);
renderer.outputColorSpace = SRGBColorSpace;
renderer.toneMapping = ACESFilmicToneMapping;
renderer.toneMappingExposure = 1.05;
renderer.shadowMap.enabled = true;
renderer.shadowMap.type = PCFShadowMap;

const scene = new Scene();
const camera = new PerspectiveCamera(26, 1, 0.1, 100);
const target = new Vector3(0, -0.45, 0);

function material(color, roughness = 0.62, extra = {}) {
  return new MeshStandardMaterial({ color: new Color(color), roughness, metalness: 0, ...extra });
}
const skin = material("#e9b99a", 0.55);
const skinDark = material("#d89f80", 0.6);
const lips = material("#b85f5f", 0.45);
const hairMat = material("#3b2a20", 0.8);
const browMat = material("#2e2019", 0.85);
const white = material("#f7f5f0", 0.25);
const irisMat = material("#4a6fa5", 0.3);
const pupilMat = material("#0b0d12", 0.2);
const shirt = material("#34507a", 0.8);
const blush = material("#f08a8a", 0.6, { transparent: true, opacity: 0.22, depthWrite: false });
const collar = material("#2a3f61", 0.85);

function mesh(geometry, mat, { shadow = true } = {}) {
  const m = new Mesh(geometry, mat);
  m.castShadow = shadow;
  m.receiveShadow = true;
  return m;
}

// Parts are placed in head coordinates (one unit: the skull's half height, origin at its
// centre, as hmjax/render/head.py); headBone sits at PIVOT and `head` undoes the offset.
const body = new Group();
const headBone = new Object3D();
headBone.name = "headBone";
headBone.position.copy(PIVOT);
headBone.rotation.order = "ZYX";
const head = new Group();
head.position.copy(PIVOT).multiplyScalar(-1);
headBone.add(head);
scene.add(body, headBone);

/** The skull: a sphere narrowed to a jaw and chin below the cheekbones. */
function skullGeometry(radius = 1, width = 96, height = 72) {
  const g = new SphereGeometry(radius, width, height);
  const p = g.attributes.position;
  const v = new Vector3();
  for (let i = 0; i < p.count; i++) {
    v.fromBufferAttribute(p, i);
    const below = Math.max(0, -v.y / radius - 0.05); // 0 above the cheekbones, to 0.95 at the chin
    const taper = 1 - 0.24 * below * below;
    const front = Math.max(0, v.z);
    v.x *= 0.78 * taper;
    v.z *= 0.88 * (1 - 0.22 * below * below * (1 - front));
    v.z += 0.05 * below * front * radius; // chin forward
    v.y *= 1.02;
    if (v.z < 0) v.z *= 1 + 0.08 * Math.max(0, v.y / radius); // rounder back of the head
    p.setXYZ(i, v.x, v.y, v.z);
  }
  g.computeVertexNormals();
  return g;
}

/** A point on the skull's front at (x, y) and its outward normal (ellipsoid estimate). */
function onFace(x, y, lift = 0) {
  const a = [0.78, 1.0, 0.88];
  const z = a[2] * Math.sqrt(Math.max(1e-4, 1 - (x / a[0]) ** 2 - (y / a[1]) ** 2));
  const n = new Vector3(x / a[0] ** 2, y / a[1] ** 2, z / a[2] ** 2).normalize();
  return { p: new Vector3(x, y, z).addScaledVector(n, lift), n };
}

function buildHead() {
  head.add(mesh(skullGeometry(), skin));

  // Hair: the skull's shell kept above a hairline that is high at the forehead and falls
  // to the nape (as hmjax/render/head.py), a little larger than the skull.
  const hair = skullGeometry(1.045, 128, 96);
  const pos = hair.attributes.position;
  const index = hair.index.array;
  const kept = [];
  const hairline = (z) => (z > 0.45 ? 0.53 : z > -0.3 ? -0.08 + (0.61 * (z + 0.3)) / 0.75 : -0.45 + (0.37 * (z + 1)) / 0.7);
  for (let i = 0; i < index.length; i += 3) {
    let y = 0;
    let z = 0;
    for (let k = 0; k < 3; k++) {
      y += pos.getY(index[i + k]) / 3;
      z += pos.getZ(index[i + k]) / 3;
    }
    const x = pos.getX(index[i]) / 0.8;
    const temples = z > 0 ? 0.2 * x * x : 0; // the hairline dips at the temples
    if (y > hairline(z / 0.92) - temples) kept.push(index[i], index[i + 1], index[i + 2]);
  }
  hair.setIndex(kept);
  head.add(mesh(hair, hairMat));

  // Eyes: whites, irises and pupils in a group that blinks (scales flat) now and then.
  const eyes = [];
  for (const side of [-1, 1]) {
    const { p, n } = onFace(0.29 * side, 0.1, -0.07);
    const eye = new Group();
    eye.position.copy(p);
    eye.lookAt(p.clone().add(n.clone().lerp(new Vector3(0, 0, 1), 0.6)));
    const ball = mesh(new SphereGeometry(0.125, 32, 24), white, { shadow: false });
    const iris = mesh(new SphereGeometry(0.062, 24, 16), irisMat, { shadow: false });
    iris.scale.set(1, 1, 0.45);
    iris.position.z = 0.105;
    const pupil = mesh(new SphereGeometry(0.032, 16, 12), pupilMat, { shadow: false });
    pupil.scale.set(1, 1, 0.4);
    pupil.position.z = 0.128;
    eye.add(ball, iris, pupil);
    const lid = mesh(new SphereGeometry(0.134, 32, 16, 0, Math.PI * 2, 0, Math.PI * 0.4), skinDark, { shadow: false });
    lid.rotation.x = -0.12;
    eye.add(lid);
    head.add(eye);
    eyes.push(eye);

    const brow = mesh(new CapsuleGeometry(0.026, 0.2, 6, 12), browMat);
    const b = onFace(0.29 * side, 0.3, 0.01);
    brow.position.copy(b.p);
    brow.rotation.set(-0.25, -0.45 * side, Math.PI / 2 + 0.16 * side);
    head.add(brow);

    const cheek = mesh(new SphereGeometry(0.16, 24, 16), blush, { shadow: false });
    cheek.scale.set(1, 0.7, 0.25);
    const c = onFace(0.42 * side, -0.22, -0.025);
    cheek.position.copy(c.p);
    cheek.lookAt(c.p.clone().add(c.n));
    head.add(cheek);

    const ear = mesh(new SphereGeometry(1, 24, 16), skinDark);
    ear.scale.set(0.06, 0.2, 0.13);
    ear.position.set(side * 0.76, 0.02, -0.06);
    ear.rotation.y = -0.35 * side;
    head.add(ear);
  }

  // Nose: a lathe profile (bridge to tip), tipped forward, and two nostril wings.
  const profile = [
    [0.0, 0.0], [0.05, 0.02], [0.065, 0.1], [0.07, 0.2], [0.085, 0.28], [0.06, 0.33], [0.0, 0.345],
  ].map(([r, h]) => new Vector2(r, h));
  const nose = mesh(new LatheGeometry(profile, 28), skin);
  const np = onFace(0, 0.09, -0.02);
  nose.position.copy(np.p);
  nose.rotation.x = Math.PI - 0.55; // point down and out of the face
  nose.scale.set(1, 1, 0.8);
  head.add(nose);
  for (const side of [-1, 1]) {
    const wing = mesh(new SphereGeometry(0.05, 16, 12), skin);
    wing.scale.set(1, 0.8, 0.6);
    wing.position.copy(onFace(0.075 * side, -0.215, 0.015).p);
    head.add(wing);
  }

  // Mouth: a soft smile (a torus arc) with a fuller lower lip.
  const smile = mesh(new TorusGeometry(0.17, 0.024, 10, 36, Math.PI * 0.62), lips, { shadow: false });
  const m = onFace(0, -0.43, -0.035);
  smile.position.copy(m.p);
  smile.rotation.set(-0.3, 0, Math.PI + Math.PI * 0.19);
  head.add(smile);
  const lower = mesh(new CapsuleGeometry(0.03, 0.13, 6, 12), lips, { shadow: false });
  lower.position.copy(onFace(0, -0.575, -0.015).p);
  lower.rotation.set(-0.5, 0, Math.PI / 2);
  lower.scale.set(1, 1, 0.7);
  head.add(lower);
  return eyes;
}

function buildBody() {
  const neck = mesh(new CylinderGeometry(0.35, 0.42, 1.1, 40), skin);
  neck.position.set(0, -1.2, -0.16);
  body.add(neck);
  // Shoulders and chest: the upper half of a squashed sphere, closed by a lathe below.
  const torso = mesh(new SphereGeometry(1, 64, 32, 0, Math.PI * 2, 0, Math.PI * 0.62), shirt);
  torso.scale.set(1.55, 0.75, 0.62);
  torso.position.set(0, -2.14, -0.2);
  body.add(torso);
  const ring = mesh(new TorusGeometry(0.4, 0.075, 14, 40), collar);
  ring.rotation.x = Math.PI / 2 - 0.12;
  ring.scale.set(1, 0.85, 1);
  ring.position.set(0, -1.47, -0.13);
  body.add(ring);
}

const eyes = buildHead();
buildBody();

scene.add(new HemisphereLight(0xdde8ff, 0x2a2230, 1.2));
const key = new DirectionalLight(0xfff1e0, 2.4);
key.position.set(-3.5, 4, 6);
key.castShadow = true;
key.shadow.mapSize.set(1024, 1024);
key.shadow.camera.left = -3;
key.shadow.camera.right = 3;
key.shadow.camera.top = 3;
key.shadow.camera.bottom = -4;
key.shadow.bias = -0.001;
key.shadow.normalBias = 0.05;
const fill = new DirectionalLight(0xb8c8ff, 0.5);
fill.position.set(5, 0.5, 4);
const rim = new DirectionalLight(0x9fb4ff, 2.2);
rim.position.set(2.5, 3, -5);
const rim2 = new DirectionalLight(0xffc8e8, 1.0);
rim2.position.set(-3, 1, -4);
scene.add(key, fill, rim, rim2);

function resize() {
  const w = ui.head.clientWidth;
  const h = ui.head.clientHeight;
  if (!w || !h) return;
  renderer.setPixelRatio(maxPixelRatio * resolution);
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  // Fit the head and shoulders (about 3.9 units high, 3.4 wide) whatever the aspect.
  const half = Math.max(1.9, 1.6 / camera.aspect);
  const distance = half / Math.tan((camera.fov / 2) * DEG);
  camera.position.set(distance * 0.16, target.y + distance * 0.06, distance);
  camera.lookAt(target);
  camera.updateProjectionMatrix();
}
new ResizeObserver(resize).observe(ui.head);
resize();

// ---------------------------------------------------------------------------------------
// The stream, the audio and the clock
// ---------------------------------------------------------------------------------------

let ctx = null; // one AudioContext, made on the first click
const s = {
  state: "idle",
  socket: null,
  generation: 0,
  ready: null,
  end: null,
  error: null,
  closeCode: null,
  frames: [], // [t, pitch, yaw, roll] at the expressiveness sent
  messages: 0,
  sampleRate: 0,
  samples: 0, // received so far
  carry: null, // an odd byte left over from a binary chunk
  startTime: null, // AudioContext time of sample 0
  firstFrameAt: null,
  firstAudioAt: null,
  sources: [],
  gain: null,
  sentExpressiveness: 1,
  clickedAt: 0,
};
let shown = [0, 0, 0]; // the pose on screen (degrees)
let neutral = [0, 0, 0];

function setStatus(state, text) {
  s.state = state;
  ui.status.dataset.state = state;
  ui.statusText.textContent = text;
  ui.speak.disabled = state === "connecting" || !ui.voice.options.length || ui.voice.disabled;
}

function detail(text, error = false) {
  ui.detail.textContent = text;
  ui.detail.classList.toggle("error", error);
}

function stopStream() {
  s.generation += 1;
  if (s.socket && s.socket.readyState <= WebSocket.OPEN) s.socket.close(1000);
  s.socket = null;
  for (const src of s.sources) {
    try {
      src.stop();
    } catch (_) {
      /* not started yet */
    }
  }
  s.sources = [];
  if (s.gain) s.gain.disconnect();
  s.gain = null;
}

function playhead() {
  if (!ctx || s.startTime === null) return -Infinity;
  return ctx.currentTime - s.startTime - (ctx.outputLatency || 0);
}

function audioEnd() {
  return s.startTime === null ? null : s.startTime + s.samples / s.sampleRate;
}

function onAudio(bytes) {
  let data = new Uint8Array(bytes);
  if (s.carry) {
    const joined = new Uint8Array(data.length + 1);
    joined[0] = s.carry;
    joined.set(data, 1);
    data = joined;
    s.carry = null;
  }
  if (data.length % 2) {
    s.carry = data[data.length - 1];
    data = data.subarray(0, data.length - 1);
  }
  const n = data.length / 2;
  if (!n) return;
  const view = new DataView(data.buffer, data.byteOffset, data.byteLength);
  const buffer = ctx.createBuffer(1, n, s.sampleRate);
  const out = buffer.getChannelData(0);
  for (let i = 0; i < n; i++) out[i] = view.getInt16(2 * i, true) / 32768;
  if (s.startTime === null) {
    s.startTime = ctx.currentTime + SAFETY_S;
    s.firstAudioAt = performance.now();
  }
  const when = s.startTime + s.samples / s.sampleRate;
  const src = ctx.createBufferSource();
  src.buffer = buffer;
  src.connect(s.gain);
  const now = ctx.currentTime;
  if (now > when) src.start(now, Math.min(now - when, buffer.duration)); // late: keep the timeline
  else src.start(when);
  src.onended = () => {
    const k = s.sources.indexOf(src);
    if (k >= 0) s.sources.splice(k, 1);
  };
  s.sources.push(src);
  s.samples += n;
}

function onFrames(msg) {
  if (s.firstFrameAt === null) s.firstFrameAt = ctx.currentTime;
  const fps = msg.fps;
  msg.angles.forEach((a, j) => s.frames.push([msg.t0 + j / fps, a[0], a[1], a[2]]));
  s.messages += 1;
}

function describeReady() {
  const r = s.ready;
  const parts = [`${r.duration_s.toFixed(2)} s of speech`, `model lag ${Math.round(r.lag_s * 1000)} ms`];
  if (s.firstAudioAt !== null) parts.push(`audio after ${Math.round(s.firstAudioAt - s.clickedAt)} ms`);
  if (s.firstFrameAt !== null && s.startTime !== null) {
    const ahead = (s.startTime - s.firstFrameAt) * 1000;
    parts.push(ahead >= 0 ? `first frame ${Math.round(ahead)} ms before its audio` : `first frame ${Math.round(-ahead)} ms late`);
  }
  return parts.join(" · ");
}

async function speak() {
  stopStream();
  if (!ctx) ctx = new AudioContext();
  if (ctx.state !== "running") {
    try {
      await ctx.resume();
    } catch (_) {
      /* reported below if it stays suspended */
    }
  }
  const generation = s.generation;
  Object.assign(s, {
    ready: null, end: null, error: null, closeCode: null, frames: [], messages: 0, samples: 0,
    carry: null, startTime: null, firstFrameAt: null, firstAudioAt: null, sources: [],
    clickedAt: performance.now(), sentExpressiveness: Number(ui.expr.value),
  });
  s.gain = ctx.createGain();
  s.gain.connect(ctx.destination);
  setStatus("connecting", "Connecting…");
  detail("");
  const scheme = location.protocol === "https:" ? "wss:" : "ws:";
  let socket;
  try {
    socket = new WebSocket(`${scheme}//${location.host}${withToken("/v1/speak-stream")}`);
  } catch (err) {
    setStatus("error", `Cannot open the stream: ${err.message}`);
    return;
  }
  socket.binaryType = "arraybuffer";
  s.socket = socket;
  const live = () => generation === s.generation;
  socket.onopen = () => {
    if (!live()) return;
    socket.send(JSON.stringify({
      text: ui.text.value,
      voice: ui.voice.value,
      expressiveness: s.sentExpressiveness,
      chunk_ms: 100,
    }));
  };
  socket.onmessage = (event) => {
    if (!live()) return;
    if (event.data instanceof ArrayBuffer) {
      if (s.ready) onAudio(event.data);
      return;
    }
    let msg;
    try {
      msg = JSON.parse(event.data);
    } catch (_) {
      return;
    }
    if (msg.error !== undefined) {
      s.error = msg;
      setStatus("error", `Error ${msg.code}: ${msg.error}`);
      detail(msg.error, true);
    } else if (msg.ready) {
      s.ready = msg;
      s.sampleRate = msg.sample_rate;
      neutral = msg.neutral.slice();
      setStatus("speaking", `Speaking · ${msg.voice}`);
      detail(describeReady());
    } else if (msg.angles) {
      onFrames(msg);
      if (s.messages === 1) detail(describeReady());
    } else if (msg.end) {
      s.end = msg;
      detail(describeReady());
    }
  };
  socket.onerror = () => {};
  socket.onclose = (event) => {
    if (!live()) return;
    s.closeCode = event.code;
    s.socket = null;
    if (s.error) {
      setStatus("error", `Error ${s.error.code}: ${s.error.error} (closed ${event.code})`);
    } else if (!s.end) {
      const why = event.reason ? `: ${event.reason}` : "";
      setStatus("error", `The stream closed early (code ${event.code}${why})`);
      detail(s.ready ? "Stopped: part of the speech is missing." : "The server did not answer.", true);
    }
  };
}

// ---------------------------------------------------------------------------------------
// The pose at the playhead
// ---------------------------------------------------------------------------------------

function expressivenessFactor() {
  const sent = s.sentExpressiveness;
  return sent > 0 ? Number(ui.expr.value) / sent : 1;
}

function rescale(a, k) {
  return [0, 1, 2].map((i) => neutral[i] + k * (a[i] - neutral[i]));
}

/** Linear interpolation of the received frames at time t (they are in time order). */
function frameAt(t) {
  const f = s.frames;
  let lo = 0;
  let hi = f.length - 1;
  if (t <= f[0][0]) return f[0].slice(1);
  if (t >= f[hi][0]) return f[hi].slice(1);
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (f[mid][0] <= t) lo = mid;
    else hi = mid;
  }
  const w = (t - f[lo][0]) / (f[hi][0] - f[lo][0]);
  return [1, 2, 3].map((i) => f[lo][i] + w * (f[hi][i] - f[lo][i]));
}

/** The pose to show now and whether it is exact (on the frames) or eased towards. */
function targetPose(ph) {
  const f = s.frames;
  if (!f.length || ph < f[0][0]) return { pose: neutral, exact: false };
  const last = f[f.length - 1][0];
  const k = expressivenessFactor();
  if (ph <= last || !s.end) return { pose: rescale(frameAt(ph), k), exact: true };
  const w = MathUtils.smoothstep(ph - last, 0, EASE_S);
  const a = rescale(f[f.length - 1].slice(1), k);
  return { pose: [0, 1, 2].map((i) => a[i] + w * (neutral[i] - a[i])), exact: true };
}

let lastFrameTime = performance.now();
let slowFrames = 0;
let frameCount = 0;

/** Fewer pixels while frames take over 40 ms (checked every 20 frames, down to half). */
function adapt(dt) {
  if (!adaptive || resolution <= 0.5) return;
  frameCount += 1;
  if (dt > 0.04) slowFrames += 1;
  if (frameCount < 20) return;
  if (slowFrames > 10) {
    resolution = Math.max(0.5, resolution * 0.7);
    resize();
  }
  frameCount = 0;
  slowFrames = 0;
}
let nextBlink = performance.now() + 2500;
let blinkStart = -1;

function tick(now) {
  const dt = Math.min(0.1, (now - lastFrameTime) / 1000);
  lastFrameTime = now;
  adapt(dt);
  const ph = playhead();
  const { pose, exact } = targetPose(ph);
  if (exact) shown = pose.slice();
  else shown = shown.map((v, i) => v + (pose[i] - v) * (1 - Math.exp(-dt / 0.12)));
  headBone.rotation.set(shown[0] * DEG, shown[1] * DEG, shown[2] * DEG, "ZYX");

  // Blink now and then (the eyes only; nothing but the frames moves the head).
  if (now > nextBlink && blinkStart < 0) blinkStart = now;
  let open = 1;
  if (blinkStart >= 0) {
    const u = (now - blinkStart) / 150;
    if (u >= 1) {
      blinkStart = -1;
      nextBlink = now + 2200 + Math.random() * 3500;
    } else open = Math.abs(1 - 2 * u);
  }
  for (const eye of eyes) eye.scale.y = 0.08 + 0.92 * open;

  if (s.state === "speaking" && s.end && ctx && ctx.currentTime > audioEnd() + (ctx.outputLatency || 0)) {
    setStatus("done", `Done · ${s.end.frames} frames, ${s.end.duration_s.toFixed(2)} s`);
  }
  renderer.render(scene, camera);
  drawPlot(ph);
  ui.readout.forEach((el, i) => (el.textContent = `${shown[i].toFixed(1)}°`));
  requestAnimationFrame(tick);
}

// ---------------------------------------------------------------------------------------
// The plot: the frames played (bright) and those received ahead of the audio (faint)
// ---------------------------------------------------------------------------------------

const plotCtx = ui.plot.getContext("2d");
const css = getComputedStyle(document.documentElement);
const COLORS = ["--pitch", "--yaw", "--roll"].map((v) => css.getPropertyValue(v).trim());
let plotRange = 6;

function drawPlot(ph) {
  const dpr = Math.min(window.devicePixelRatio || 1, 2);
  const w = ui.plot.clientWidth;
  const h = ui.plot.clientHeight;
  if (ui.plot.width !== Math.round(w * dpr) || ui.plot.height !== Math.round(h * dpr)) {
    ui.plot.width = Math.round(w * dpr);
    ui.plot.height = Math.round(h * dpr);
  }
  const g = plotCtx;
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  const f = s.frames;
  const k = expressivenessFactor();
  const last = f.length ? f[f.length - 1][0] : 0;
  const now = Number.isFinite(ph) ? Math.min(Math.max(ph, 0), last + EASE_S) : 0;
  const t1 = now + PLOT_AHEAD_S;
  const t0 = t1 - PLOT_SPAN_S;
  const lo = f.length ? Math.max(0, Math.floor((t0 - f[0][0]) * (s.ready ? s.ready.fps : 120)) - 1) : 0;
  // Range: symmetric about zero, grows at once, shrinks slowly.
  let peak = 3;
  for (let j = lo; j < f.length && f[j][0] <= t1; j++) {
    for (let i = 1; i < 4; i++) peak = Math.max(peak, Math.abs(neutral[i - 1] + k * (f[j][i] - neutral[i - 1])));
  }
  plotRange = peak > plotRange ? peak : plotRange + (peak - plotRange) * 0.02;
  const range = Math.ceil(plotRange * 1.15);
  const x = (t) => ((t - t0) / (t1 - t0)) * w;
  const y = (v) => h / 2 - (v / range) * (h / 2 - 8);

  g.lineWidth = 1;
  g.strokeStyle = "rgba(148,163,184,0.14)";
  g.fillStyle = "rgba(139,152,169,0.8)";
  g.font = "10px system-ui, sans-serif";
  for (const v of [-range, 0, range]) {
    g.beginPath();
    g.moveTo(0, y(v));
    g.lineTo(w, y(v));
    g.stroke();
    g.fillText(`${v > 0 ? "+" : ""}${v}°`, 6, y(v) + (v === range ? 11 : v === -range ? -4 : -3));
  }
  for (let sec = Math.ceil(t0); sec <= t1; sec++) {
    g.beginPath();
    g.moveTo(x(sec), 0);
    g.lineTo(x(sec), h);
    g.stroke();
  }
  // The frames: played (bright, up to "now") and received ahead of the audio (faint).
  const line = (i, from, to) => {
    g.beginPath();
    let started = false;
    for (let j = lo; j < f.length; j++) {
      const t = f[j][0];
      if (t < from) continue;
      if (t > to) break;
      const v = neutral[i] + k * (f[j][i + 1] - neutral[i]);
      if (started) g.lineTo(x(t), y(v));
      else g.moveTo(x(t), y(v));
      started = true;
    }
    g.stroke();
  };
  g.lineJoin = "round";
  for (let i = 0; i < 3; i++) {
    g.strokeStyle = COLORS[i];
    g.globalAlpha = 0.3;
    g.lineWidth = 1.5;
    line(i, now, t1);
    g.globalAlpha = 1;
    g.lineWidth = 2;
    line(i, t0, now);
  }
  g.strokeStyle = "rgba(230,237,243,0.55)";
  g.lineWidth = 1;
  g.setLineDash([3, 3]);
  g.beginPath();
  g.moveTo(x(now), 0);
  g.lineTo(x(now), h);
  g.stroke();
  g.setLineDash([]);
}

// ---------------------------------------------------------------------------------------
// Wiring
// ---------------------------------------------------------------------------------------

ui.expr.addEventListener("input", () => {
  ui.exprValue.textContent = Number(ui.expr.value).toFixed(2);
});
ui.form.addEventListener("submit", (event) => {
  event.preventDefault();
  if (s.state === "connecting") return;
  speak().catch((err) => setStatus("error", `Could not start: ${err.message}`));
});
ui.text.addEventListener("keydown", (event) => {
  if (event.key === "Enter" && (event.ctrlKey || event.metaKey)) ui.form.requestSubmit();
});

async function loadVoices() {
  try {
    const response = await fetch(withToken("/healthz"), { cache: "no-store" });
    const body = await response.json().catch(() => ({}));
    // 503 "degraded": a worker is being restarted; the models are still listed
    if (!response.ok && !body.models) throw new Error(body.error || `HTTP ${response.status}`);
    ui.voice.replaceChildren(
      ...body.models.map((m) => {
        const option = document.createElement("option");
        option.value = m.voice;
        option.textContent = m.aliases && m.aliases.length ? `${m.aliases[0]} (${m.voice})` : m.voice;
        option.selected = m.voice === body.default_voice;
        return option;
      }),
    );
    ui.voice.disabled = false;
    setStatus("idle", "Ready");
  } catch (err) {
    ui.voice.replaceChildren(new Option("unavailable", ""));
    setStatus("error", `Cannot reach the server: ${err.message}`);
  }
}

const readBack = new Euler();
window.hmjaxPage = {
  get state() {
    return s.state;
  },
  get frames() {
    return s.frames;
  },
  get ready() {
    return s.ready;
  },
  get end() {
    return s.end;
  },
  get error() {
    return s.error;
  },
  get closeCode() {
    return s.closeCode;
  },
  get firstFrameAt() {
    return s.firstFrameAt;
  },
  get audioStartAt() {
    return s.startTime;
  },
  get audioEndAt() {
    return audioEnd();
  },
  get frameMessages() {
    return s.messages;
  },
  playhead,
  /** The bone's (pitch, yaw, roll) in degrees, decomposed from its quaternion. */
  headRotation() {
    readBack.setFromQuaternion(headBone.quaternion, "ZYX");
    return [readBack.x / DEG, readBack.y / DEG, readBack.z / DEG];
  },
  /** The bone's local rotation matrix, row-major 3x3 (maps head to body coordinates). */
  headMatrix() {
    headBone.updateMatrix();
    const e = headBone.matrix.elements; // column-major 4x4
    return [[e[0], e[4], e[8]], [e[1], e[5], e[9]], [e[2], e[6], e[10]]];
  },
  audioContextTime() {
    return ctx ? ctx.currentTime : null;
  },
  audioContextState() {
    return ctx ? ctx.state : null;
  },
};

loadVoices();
requestAnimationFrame(tick);
