// The viewer page: the scene from scene.json drawn with three.js (world Z up, metres), playback,
// and posing by dragging joints; the server solves the IK over the WebSocket.
// window.viewer exposes the state and the camera matrices to tests and benchmarks.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const SKELETON_COLORS = [[0.25, 0.45, 0.85], [0.95, 0.55, 0.15], [0.6, 0.35, 0.75], [0.2, 0.65, 0.6]];
const JOINT_RADIUS = 0.025, BONE_RADIUS = 0.014, MARKER_RADIUS = 0.012;
const $ = (id) => document.getElementById(id);
// colours are given as on screen (render's palette is sRGB); three.js works in linear RGB
const srgb = (rgb) => new THREE.Color().setRGB(rgb[0], rgb[1], rgb[2], THREE.SRGBColorSpace);

const state = {
  data: null, frame: 0, time: 0, playing: false, layout: 'side', actors: [], active: 0,
  ws: null, drag: null, inflight: null, queue: [], nextId: 1,
  latencies: [], lastPose: {}, lastTarget: null, lastSaved: null, errors: [], keys: {}, highlight: null,
  dirty: true, received: 0, waiters: [],
};

// Without a GPU (SwiftShader, llvmpipe) every multisample and every triangle is paid on the CPU: a
// redraw of this scene at 1280x720 took ~60 ms there with 4x MSAA and 16x12 spheres, ~35 ms without.
// Such renderers get no MSAA and coarser spheres; a real GPU gets both, at no cost to the frame rate.
function softwareRenderer() {
  try {
    const gl = document.createElement('canvas').getContext('webgl2') || document.createElement('canvas').getContext('webgl');
    if (!gl) return null;
    const info = gl.getExtension('WEBGL_debug_renderer_info');
    const name = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    const lose = gl.getExtension('WEBGL_lose_context');
    if (lose) lose.loseContext();  // the probe's context is not kept: browsers limit their number
    return /swiftshader|llvmpipe|softpipe|software/i.test(name) ? name : null;
  } catch (err) {
    return null;
  }
}
const SOFTWARE_GL = softwareRenderer();
const renderer = new THREE.WebGLRenderer({ antialias: !SOFTWARE_GL });
renderer.setPixelRatio(window.devicePixelRatio);
$('stage').appendChild(renderer.domElement);
const scene3 = new THREE.Scene();
scene3.background = srgb([0.13, 0.14, 0.16]);
const camera = new THREE.PerspectiveCamera(40, 1, 0.05, 200);
camera.up.set(0, 0, 1);
const controls = new OrbitControls(camera, renderer.domElement);
controls.addEventListener('change', () => { state.dirty = true; });
scene3.add(new THREE.HemisphereLight(0xffffff, 0x404040, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 1.6);
sun.position.set(3, -4, 8);
scene3.add(sun);
const grid = new THREE.GridHelper(20, 40, 0x777777, 0x444444);
grid.rotation.x = Math.PI / 2;  // GridHelper lies in XZ; the floor is z = 0
scene3.add(grid);

const sphereGeo = SOFTWARE_GL ? new THREE.SphereGeometry(1, 10, 7) : new THREE.SphereGeometry(1, 16, 12);
const boneGeo = new THREE.CylinderGeometry(1, 1, 1, 10);  // along +Y, unit length, centred
const discGeo = new THREE.CircleGeometry(1, 24);
const pinGeo = new THREE.BoxGeometry(0.045, 0.045, 0.045);
const highlightMesh = new THREE.Mesh(new THREE.SphereGeometry(JOINT_RADIUS * 1.2, 20, 14),
  new THREE.MeshBasicMaterial({ color: 0xff00ff, depthTest: false }));
highlightMesh.renderOrder = 999;
highlightMesh.visible = false;
scene3.add(highlightMesh);

function colorOfResidual(r, rc) {
  if (r === null || r === undefined || Number.isNaN(r)) return rc.unknown;
  if (r <= rc.good) return rc.ok;
  if (r <= rc.bad) return rc.warn;
  return rc.bad_color;
}

function buildActor(a, index) {
  const group = new THREE.Group();
  scene3.add(group);
  const col = SKELETON_COLORS[index % SKELETON_COLORS.length];
  const actor = { data: a, group, index, offset: new THREE.Vector3(), working: null, pins: new Set() };
  const J = a.joints.length;
  if (J > 0) {
    actor.joints = new THREE.InstancedMesh(sphereGeo, new THREE.MeshStandardMaterial({ color: srgb(col.map((v) => Math.min(1, v * 1.2))) }), J);
    actor.bones = a.parents.map((p, j) => [p, j]).filter(([p]) => p >= 0);
    actor.boneMesh = new THREE.InstancedMesh(boneGeo, new THREE.MeshStandardMaterial({ color: srgb(col) }), Math.max(1, actor.bones.length));
    actor.joints.userData.actor = index;
    actor.pinMesh = new THREE.InstancedMesh(pinGeo, new THREE.MeshBasicMaterial({ color: 0xf2f2f2, wireframe: true }), J);
    actor.pinMesh.count = 0;
    group.add(actor.joints, actor.boneMesh, actor.pinMesh);
  }
  if (a.markers) {
    const M = a.markers.names.length;
    actor.markerMesh = new THREE.InstancedMesh(sphereGeo, new THREE.MeshBasicMaterial({ color: 0xffffff }), Math.max(1, M));
    group.add(actor.markerMesh);
  }
  if (a.contacts && a.feet.length) {
    actor.discs = new THREE.InstancedMesh(discGeo, new THREE.MeshBasicMaterial({ color: 0x30e0ff, transparent: true, opacity: 0.7 }), a.feet.length);
    group.add(actor.discs);
  }
  return actor;
}

function actorFrame(actor) {
  const f = Math.round(state.time * actor.data.rate);
  return Math.max(0, Math.min(actor.data.frames - 1, f));
}

// joint positions (flat J*3) the actor shows now: the pose being edited, else the motion's frame
function shownPositions(actor) {
  const f = actorFrame(actor);
  if (actor.working && actor.working.frame === f) return actor.working.positions;
  const J = actor.data.joints.length;
  return actor.data.positions.slice(f * J * 3, (f + 1) * J * 3);
}

const m4 = new THREE.Matrix4(), q4 = new THREE.Quaternion(), v1 = new THREE.Vector3(), v2 = new THREE.Vector3();
const yAxis = new THREE.Vector3(0, 1, 0), one = new THREE.Vector3();

function updateActor(actor) {
  const a = actor.data, f = actorFrame(actor), rc = state.data.residual_colors;
  actor.group.position.copy(actor.offset);
  if (actor.joints) {
    const P = shownPositions(actor);
    for (let j = 0; j < a.joints.length; j++) {
      m4.makeScale(JOINT_RADIUS, JOINT_RADIUS, JOINT_RADIUS).setPosition(P[3 * j], P[3 * j + 1], P[3 * j + 2]);
      actor.joints.setMatrixAt(j, m4);
    }
    actor.bones.forEach(([p, j], i) => {
      v1.set(P[3 * p], P[3 * p + 1], P[3 * p + 2]);
      v2.set(P[3 * j], P[3 * j + 1], P[3 * j + 2]);
      const len = v1.distanceTo(v2);
      q4.setFromUnitVectors(yAxis, v2.clone().sub(v1).normalize());
      one.set(BONE_RADIUS, len, BONE_RADIUS);
      m4.compose(v1.add(v2).multiplyScalar(0.5), q4, one);
      actor.boneMesh.setMatrixAt(i, m4);
    });
    const pinned = actor.data.editable ? pinsFor(actor, -1) : [];
    pinned.forEach((j, i) => actor.pinMesh.setMatrixAt(i, m4.makeTranslation(P[3 * j], P[3 * j + 1], P[3 * j + 2])));
    actor.pinMesh.count = pinned.length;
    actor.pinMesh.instanceMatrix.needsUpdate = true;
    actor.joints.instanceMatrix.needsUpdate = true;
    actor.boneMesh.instanceMatrix.needsUpdate = true;
    actor.joints.computeBoundingSphere();
    if (actor.discs) {
      const F = a.feet.length;
      a.feet.forEach((j, i) => {
        const on = a.contacts[f * F + i] === 1;
        const s = on ? 0.06 : 0;
        m4.makeScale(s, s, s).setPosition(P[3 * j], P[3 * j + 1], 0.001);
        actor.discs.setMatrixAt(i, m4);
      });
      actor.discs.instanceMatrix.needsUpdate = true;
    }
  }
  if (actor.markerMesh) {
    const mk = a.markers, M = mk.names.length;
    const color = new THREE.Color();
    for (let m = 0; m < M; m++) {
      const k = (f * M + m) * 3, x = mk.positions[k];
      const s = x === null ? 0 : MARKER_RADIUS;  // a missing sample is not drawn
      m4.makeScale(s, s, s).setPosition(x ?? 0, mk.positions[k + 1] ?? 0, mk.positions[k + 2] ?? 0);
      actor.markerMesh.setMatrixAt(m, m4);
      actor.markerMesh.setColorAt(m, color.setRGB(...colorOfResidual(mk.residuals[f * M + m], rc), THREE.SRGBColorSpace));
    }
    actor.markerMesh.instanceMatrix.needsUpdate = true;
    if (actor.markerMesh.instanceColor) actor.markerMesh.instanceColor.needsUpdate = true;
  }
}

function layout() {
  // side by side: each actor in its own lane along -Y (the subject's right), overlaid: all at the origin
  let y = 0;
  state.actors.forEach((actor) => {
    actor.offset.set(0, state.layout === 'side' ? y : 0, 0);
    const w = actor.extent ?? 1.0;
    y -= w + 0.8;
  });
  state.dirty = true;
}

function extentOf(a) {
  const P = a.joints.length ? a.positions : (a.markers ? a.markers.positions : []);
  let lo = Infinity, hi = -Infinity;
  for (let i = 1; i < P.length; i += 3) if (P[i] !== null) { lo = Math.min(lo, P[i]); hi = Math.max(hi, P[i]); }
  return Number.isFinite(hi - lo) ? hi - lo : 1.0;
}

function frameCamera() {
  const box = new THREE.Box3();
  state.actors.forEach((actor) => {
    const P = actor.joints ? shownPositions(actor) : [];
    for (let i = 0; i + 2 < P.length; i += 3) box.expandByPoint(v1.set(P[i], P[i + 1], P[i + 2]).add(actor.offset));
  });
  if (box.isEmpty()) box.set(new THREE.Vector3(-1, -1, 0), new THREE.Vector3(1, 1, 1.8));
  const c = box.getCenter(new THREE.Vector3()), size = Math.max(box.getSize(v2).length(), 1.0);
  camera.position.set(c.x + 0.9 * size, c.y - 1.6 * size, c.z + 0.5 * size);
  controls.target.copy(c);
  controls.update();
}

function resize() {
  const w = window.innerWidth, h = window.innerHeight;
  renderer.setSize(w, h);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
  state.dirty = true;
}

function draw() {
  state.actors.forEach(updateActor);
  if (state.highlight) {
    const [ai, j] = state.highlight, actor = state.actors[ai], P = shownPositions(actor);
    highlightMesh.position.set(P[3 * j], P[3 * j + 1], P[3 * j + 2]).add(actor.offset);
    highlightMesh.visible = true;
  } else highlightMesh.visible = false;
  camera.updateMatrixWorld();
  renderer.render(scene3, camera);
  state.dirty = false;
  hud();
}

// a report's per-frame RMS, else the RMS of the markers' residuals at the frame (as render's HUD)
function frameRms(a, f) {
  if (a.rms && a.rms[f] !== null && a.rms[f] !== undefined) return a.rms[f];
  if (!a.markers) return null;
  const M = a.markers.names.length;
  let sum = 0, n = 0;
  for (let m = 0; m < M; m++) {
    const r = a.markers.residuals[f * M + m];
    if (r !== null) { sum += r * r; n += 1; }
  }
  return n ? Math.sqrt(sum / n) : null;
}

function hud() {
  const a0 = state.actors[0]?.data;
  if (!a0) return;
  const f0 = actorFrame(state.actors[0]);
  const lines = [`frame ${f0} / ${a0.frames - 1}   t = ${state.time.toFixed(3)} s`];
  state.actors.forEach((actor) => {
    const a = actor.data, f = actorFrame(actor);
    let text = `${a.name}: frame ${f}`;
    const rms = frameRms(a, f);
    if (rms !== null) text += `, marker RMS ${(rms * 1000).toFixed(1)} mm`;
    const keys = state.keys[actor.index];
    if (keys && keys.length) text += `, keys ${keys.join(' ')}`;
    if (a.note) text += `  (${a.note})`;
    lines.push(text);
  });
  const p = state.lastPose[state.active];
  if (p) lines.push(`drag: ${p.distance_mm.toFixed(2)} mm to go, pins ${p.pin_error_mm.toFixed(4)} mm, ` +
    `${p.violations} limit violations, ${p.iterations} iterations, ${p.solve_ms.toFixed(1)} ms`);
  $('hud').textContent = lines.join('\n');
  $('frameLabel').textContent = String(f0);
}

function setFrame(k) {
  const a0 = state.actors[0].data;
  k = Math.max(0, Math.min(a0.frames - 1, Math.round(k)));
  state.time = k / a0.rate;
  state.frame = k;
  $('timeline').value = String(k);
  dropStaleWorking();
  draw();
}

// an unkeyed pose is dropped when its actor shows another frame (undo on the server brings it back)
function dropStaleWorking() {
  state.actors.forEach((actor) => {
    if (actor.working && actor.working.frame !== actorFrame(actor)) {
      actor.working = null;
      send({ type: 'frame', actor: actor.index, frame: actorFrame(actor) });
    }
  });
}

// --- WebSocket ------------------------------------------------------------------------------
function send(msg) {
  if (state.ws && state.ws.readyState === WebSocket.OPEN) state.ws.send(JSON.stringify(msg));
}

function connect() {
  const base = location.pathname.replace(/[^/]*$/, '');
  const ws = new WebSocket(`ws://${location.host}${base}ws`);
  ws.onmessage = (ev) => onMessage(JSON.parse(ev.data));
  ws.onclose = () => { $('status').textContent = 'disconnected'; };
  state.ws = ws;
  return new Promise((resolve) => { ws.onopen = resolve; });
}

function onMessage(msg) {
  if (msg.type === 'pose') {
    const received = performance.now();
    const actor = state.actors[msg.actor];
    actor.working = { frame: msg.frame, positions: msg.positions };
    state.lastPose[msg.actor] = msg;
    const sent = state.inflight;
    state.inflight = null;
    draw();  // draw now: the latency counts until this pose is in the canvas
    if (sent && sent.id === msg.id) {
      const drawn = performance.now();
      requestAnimationFrame(() => {
        state.latencies.push({ id: msg.id, event: sent.eventTime, received, drawn, presented: performance.now(),
          solve_ms: msg.solve_ms, distance_mm: msg.distance_mm, pin_error_mm: msg.pin_error_mm, violations: msg.violations });
        state.waiters = state.waiters.filter(([n, resolve]) => (state.latencies.length >= n ? (resolve(), false) : true));
      });
    }
    flush();
  } else if (msg.type === 'motion') {
    const actor = state.actors[msg.actor];
    actor.data.positions = msg.positions;
    actor.working = msg.working;
    state.keys[msg.actor] = msg.keys;
    state.dirty = true;
    $('status').textContent = msg.undone === false ? 'nothing to undo' : (msg.undone ? 'undone' : `keyed (${msg.keys.length} keys)`);
  } else if (msg.type === 'saved') {
    state.lastSaved = msg;
    state.keys[msg.actor] = msg.keys;
    $('status').innerHTML = `saved <a href="${msg.url}" download>${msg.file}</a>`;
  } else if (msg.type === 'error') {
    state.errors.push(msg);
    if (state.inflight && msg.id === state.inflight.id) { state.inflight = null; flush(); }
    $('status').textContent = `error: ${msg.message}`;
  }
  state.lastMessage = msg;
  state.received += 1;
}

// one drag request in flight at a time; mouse moves meanwhile merge into the next one (a begin is
// never merged away; an end replaces a waiting move, since it carries the latest target)
function queueDrag(msg, eventTime) {
  const last = state.queue[state.queue.length - 1];
  if (last && last.msg.phase === 'move' && msg.phase !== 'begin') {
    last.msg = msg;  // keep the earlier event time: the latency counts from the first merged event
  } else {
    state.queue.push({ msg, eventTime });
  }
  flush();
}

function flush() {
  if (state.inflight || !state.queue.length) return;
  const { msg, eventTime } = state.queue.shift();
  msg.id = state.nextId++;
  state.inflight = { id: msg.id, eventTime };
  send(msg);
}

// --- mouse ----------------------------------------------------------------------------------
const raycaster = new THREE.Raycaster();
const ndc = new THREE.Vector2();

function rayFrom(ev) {
  const r = renderer.domElement.getBoundingClientRect();
  ndc.set(((ev.clientX - r.left) / r.width) * 2 - 1, -((ev.clientY - r.top) / r.height) * 2 + 1);
  camera.updateMatrixWorld();
  raycaster.setFromCamera(ndc, camera);
  return raycaster.ray;
}

function pickJoint(ev) {
  rayFrom(ev);
  const meshes = state.actors.filter((a) => a.joints && a.data.editable).map((a) => a.joints);
  const hit = raycaster.intersectObjects(meshes, false)[0];
  if (!hit) return null;
  return { actor: hit.object.userData.actor, joint: hit.instanceId };
}

// pinned while dragging: the feet (if "pin feet" is on) and the joints shift-clicked (a toggle)
function pinsFor(actor, joint) {
  const pins = new Set($('pinFeet').checked ? actor.data.feet : []);
  actor.pins.forEach((j) => pins.add(j));
  pins.delete(joint);
  return [...pins].sort((a, b) => a - b);
}

renderer.domElement.addEventListener('pointerdown', (ev) => {
  if (ev.button !== 0) return;
  const pick = pickJoint(ev);
  if (!pick) return;
  if (ev.shiftKey) {
    const pins = state.actors[pick.actor].pins;
    if (pins.has(pick.joint)) pins.delete(pick.joint); else pins.add(pick.joint);
    state.dirty = true;
    return;
  }
  const t = performance.now();
  controls.enabled = false;
  const actor = state.actors[pick.actor], P = shownPositions(actor);
  const world = new THREE.Vector3(P[3 * pick.joint], P[3 * pick.joint + 1], P[3 * pick.joint + 2]).add(actor.offset);
  const normal = camera.getWorldDirection(new THREE.Vector3());
  state.drag = { ...pick, plane: new THREE.Plane().setFromNormalAndCoplanarPoint(normal, world), frame: actorFrame(actor) };
  state.active = pick.actor;
  const target = world.clone().sub(actor.offset);
  state.lastTarget = target.toArray();
  renderer.domElement.setPointerCapture(ev.pointerId);
  queueDrag({ type: 'drag', phase: 'begin', actor: pick.actor, frame: state.drag.frame, joint: pick.joint,
    target: target.toArray(), pins: pinsFor(actor, pick.joint) }, t);
});

function dragTarget(ev) {
  const d = state.drag, actor = state.actors[d.actor];
  const p = rayFrom(ev).intersectPlane(d.plane, new THREE.Vector3());
  return p ? p.sub(actor.offset).toArray() : null;
}

renderer.domElement.addEventListener('pointermove', (ev) => {
  if (!state.drag) return;
  const t = performance.now(), target = dragTarget(ev);
  if (!target) return;
  state.lastTarget = target;
  queueDrag({ type: 'drag', phase: 'move', actor: state.drag.actor, frame: state.drag.frame, joint: state.drag.joint, target }, t);
});

renderer.domElement.addEventListener('pointerup', (ev) => {
  if (!state.drag) return;
  const t = performance.now(), target = dragTarget(ev) ?? state.lastTarget;
  state.lastTarget = target;
  queueDrag({ type: 'drag', phase: 'end', actor: state.drag.actor, frame: state.drag.frame, joint: state.drag.joint, target }, t);
  state.drag = null;
  controls.enabled = true;
});

// --- controls -------------------------------------------------------------------------------
function togglePlay() {
  state.playing = !state.playing;
  $('play').innerHTML = state.playing ? '&#10074;&#10074;' : '&#9654;';
}

function bindControls() {
  $('play').onclick = togglePlay;
  $('prev').onclick = () => setFrame(state.frame - 1);
  $('next').onclick = () => setFrame(state.frame + 1);
  $('timeline').addEventListener('input', (ev) => setFrame(Number(ev.target.value)));
  $('layout').onchange = (ev) => { state.layout = ev.target.value; layout(); };
  $('pinFeet').onchange = () => { state.dirty = true; };
  $('key').onclick = () => { const a = state.actors[state.active]; send({ type: 'key', actor: a.index, frame: actorFrame(a), blend: Number($('blend').value) || 0 }); };
  $('undo').onclick = () => send({ type: 'undo', actor: state.active });
  $('save').onclick = () => send({ type: 'save', actor: state.active, format: $('format').value });
  window.addEventListener('keydown', (ev) => {
    if (ev.target.tagName === 'INPUT' && ev.target.type !== 'range') return;
    if (ev.key === ' ') { togglePlay(); ev.preventDefault(); }
    else if (ev.key === 'ArrowLeft') setFrame(state.frame - 1);
    else if (ev.key === 'ArrowRight') setFrame(state.frame + 1);
    else if (ev.key === 'k') $('key').click();
    else if (ev.key === 'z' && (ev.ctrlKey || ev.metaKey)) $('undo').click();
  });
  window.addEventListener('resize', resize);
}

let last = performance.now();
function tick(now) {
  const dt = (now - last) / 1000;
  last = now;
  if (state.playing && !state.drag) {
    const a0 = state.actors[0].data;
    state.time += dt;
    if (state.time * a0.rate > a0.frames - 1) state.time = 0;
    state.frame = actorFrame(state.actors[0]);
    $('timeline').value = String(state.frame);
    dropStaleWorking();
    state.dirty = true;
  }
  if (state.dirty) draw();
  requestAnimationFrame(tick);
}

async function main() {
  const data = await (await fetch('scene.json')).json();
  state.data = data;
  state.actors = data.actors.map(buildActor);
  state.actors.forEach((actor) => { actor.extent = extentOf(actor.data); });
  state.active = Math.max(0, state.actors.findIndex((a) => a.data.editable));
  $('timeline').max = String(data.actors[0].frames - 1);
  layout();
  resize();
  frameCamera();
  bindControls();
  await connect();
  draw();
  requestAnimationFrame(tick);
  window.viewer.ready = true;
}

window.viewer = {
  ready: false,
  state,
  softwareGL: SOFTWARE_GL,  // the renderer's name when WebGL runs on the CPU, else null
  setFrame,
  frame: () => state.frame,
  setLayout: (mode) => { state.layout = mode; $('layout').value = mode; layout(); draw(); },
  highlight: (actor, joint) => { state.highlight = joint === null ? null : [actor, joint]; draw(); },
  offset: (actor) => state.actors[actor].offset.toArray(),
  shown: (actor) => Array.from(shownPositions(state.actors[actor])),
  cameraMatrices: () => {
    camera.updateMatrixWorld();
    const r = renderer.domElement.getBoundingClientRect();
    return { projection: camera.projectionMatrix.toArray(), view: camera.matrixWorldInverse.toArray(),
      left: r.left, top: r.top, width: r.width, height: r.height };
  },
  send,
  // resolves once n drag replies have been drawn (benchmarks wait on this instead of polling the page)
  latencies: (n) => new Promise((resolve) => {
    if (state.latencies.length >= n) resolve(); else state.waiters.push([n, resolve]);
  }),
};

main().catch((err) => { $('status').textContent = `failed: ${err}`; window.viewer.error = String(err); });
