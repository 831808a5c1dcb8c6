// VR teleoperation in the supervisor (WebXR): the robot's eyes in the headset, its head with yours,
// its hand with your right controller while you squeeze. Plain JavaScript, loaded after app.js (it
// uses its `ui`, `api`, `toast` and `$`).
//
// Every XR frame sends {"type": "vr", ...} over the websocket (llmhrc.teleop.vr checks it): the
// headset's yaw and pitch, the right controller's grip pose, the squeeze (the clutch), the
// trigger (the gripper) and the A / B buttons (mark a segment / finish; in review: save / discard).
// The stereo pair comes from /api/stereo.jpg (left | right), drawn head-locked, each half to its eye.
"use strict";

const VR_SEND_MS = 20; // at most 50 messages a second
const VR_SHOW = ["teaching", "paused", "needs_help", "teach_review"]; // when "Enter VR" is offered
const BUTTON = { trigger: 0, squeeze: 1, a: 4, b: 5 }; // the xr-standard gamepad mapping

const vr = {
  session: null,
  gl: null,
  refSpace: null,
  program: null,
  texture: null,
  haveImage: false,
  lastSent: 0,
  seq: 0,
  pressed: { a: false, b: false },
  frames: 0, // XR frames drawn (tests wait for frame counts, never time)
  images: 0, // stereo images uploaded
  lastFrame: -1,
  scale: 1.0,
  lastMessage: null, // the last message sent (shown in the teach panel)
};

async function vrSupported() {
  if (!navigator.xr || !window.isSecureContext) return false;
  try {
    return await navigator.xr.isSessionSupported("immersive-vr");
  } catch {
    return false;
  }
}

async function vrOffer() {
  const button = $("btn-vr");
  const note = $("vr-note");
  const state = ui.status?.state;
  const show = VR_SHOW.includes(state) || vr.session !== null;
  $("vr").hidden = !show;
  if (!show) return;
  const ok = await vrSupported();
  button.disabled = !ok && vr.session === null;
  note.textContent = ok
    ? "Squeeze the right grip to move the hand; trigger: gripper; A: mark, B: finish (in review: A save, B discard)."
    : window.isSecureContext
      ? "No VR headset here (WebXR immersive-vr is not available in this browser)."
      : "VR needs a secure page: open it over https (llmhrc serve --https) or through adb reverse.";
}

// ---------------------------------------------------------------------------------------- drawing

const VERTEX = `attribute vec2 pos; uniform float eye; varying vec2 uv;
void main() { uv = vec2((pos.x * 0.5 + 0.5) * 0.5 + eye * 0.5, 0.5 - pos.y * 0.5); gl_Position = vec4(pos, 0.0, 1.0); }`;
const FRAGMENT = `precision mediump float; uniform sampler2D image; varying vec2 uv;
void main() { gl_FragColor = texture2D(image, uv); }`;

function vrProgram(gl) {
  const shader = (kind, src) => {
    const s = gl.createShader(kind);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
    return s;
  };
  const p = gl.createProgram();
  gl.attachShader(p, shader(gl.VERTEX_SHADER, VERTEX));
  gl.attachShader(p, shader(gl.FRAGMENT_SHADER, FRAGMENT));
  gl.linkProgram(p);
  const buf = gl.createBuffer();
  gl.bindBuffer(gl.ARRAY_BUFFER, buf);
  gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1]), gl.STATIC_DRAW);
  const loc = gl.getAttribLocation(p, "pos");
  gl.enableVertexAttribArray(loc);
  gl.vertexAttribPointer(loc, 2, gl.FLOAT, false, 0, 0);
  const tex = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_2D, tex);
  for (const [k, v] of [
    [gl.TEXTURE_MIN_FILTER, gl.LINEAR],
    [gl.TEXTURE_MAG_FILTER, gl.LINEAR],
    [gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE],
    [gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE],
  ])
    gl.texParameteri(gl.TEXTURE_2D, k, v);
  return { program: p, texture: tex, eye: gl.getUniformLocation(p, "eye") };
}

async function vrFetchLoop() {
  // one request at a time: the next as soon as the last image is on the texture
  while (vr.session) {
    try {
      const r = await fetch("/api/stereo.jpg", { headers: { Authorization: `Bearer ${ui.token}` }, cache: "no-store" });
      if (r.status === 200) {
        const frame = Number(r.headers.get("X-Frame") || "0");
        const bitmap = await createImageBitmap(await r.blob());
        if (vr.session && vr.gl && frame !== vr.lastFrame) {
          const gl = vr.gl;
          gl.bindTexture(gl.TEXTURE_2D, vr.texture);
          gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGB, gl.RGB, gl.UNSIGNED_BYTE, bitmap);
          vr.haveImage = true;
          vr.images += 1;
          vr.lastFrame = frame;
        }
        bitmap.close();
        if (frame === 0) await new Promise((ok) => setTimeout(ok, 100)); // the head camera, until the pair renders
      } else {
        await new Promise((ok) => setTimeout(ok, 100));
      }
    } catch {
      await new Promise((ok) => setTimeout(ok, 250));
    }
  }
}

// ---------------------------------------------------------------------------------------- the XR loop

function yawPitch(q) {
  // the headset's forward (-z) rotated by its orientation: yaw left +, pitch up + (degrees)
  const { x, y, z, w } = q;
  const fx = -(2 * (x * z + w * y));
  const fy = -(2 * (y * z - w * x));
  const fz = -(1 - 2 * (x * x + y * y));
  const deg = 180 / Math.PI;
  return [Math.atan2(-fx, -fz) * deg, Math.asin(Math.max(-1, Math.min(1, fy))) * deg];
}

function vrSend(msg) {
  if (ui.ws && ui.ws.readyState === WebSocket.OPEN) ui.ws.send(JSON.stringify({ type: "vr", ...msg }));
}

function vrButtons(pad) {
  // rising edges of A and B: mark / finish while recording; save / discard in review
  const review = ui.status?.state === "teach_review";
  const out = { mark: false, done: false };
  for (const key of ["a", "b"]) {
    const down = Boolean(pad.buttons[BUTTON[key]]?.pressed);
    if (down && !vr.pressed[key]) {
      if (review) $(key === "a" ? "btn-teach-save" : "btn-teach-discard").click();
      else if (key === "a") out.mark = true;
      else out.done = true;
    }
    vr.pressed[key] = down;
  }
  return out;
}

function vrFrame(time, frame) {
  const session = frame.session;
  session.requestAnimationFrame(vrFrame);
  const gl = vr.gl;
  const layer = session.renderState.baseLayer;
  const pose = frame.getViewerPose(vr.refSpace);
  gl.bindFramebuffer(gl.FRAMEBUFFER, layer.framebuffer);
  gl.clearColor(0.05, 0.05, 0.05, 1);
  gl.clear(gl.COLOR_BUFFER_BIT);
  if (pose && vr.haveImage) {
    gl.useProgram(vr.program.program);
    gl.bindTexture(gl.TEXTURE_2D, vr.texture);
    for (const view of pose.views) {
      const vp = layer.getViewport(view);
      gl.viewport(vp.x, vp.y, vp.width, vp.height);
      gl.uniform1f(vr.program.eye, view.eye === "right" ? 1.0 : 0.0);
      gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
    }
  }
  vr.frames += 1;
  if (time - vr.lastSent < VR_SEND_MS) return;
  vr.lastSent = time;
  const msg = { active: true, tracked: false, head: null, hand: null, grip: false, trigger: 0, seq: ++vr.seq };
  msg.scale = vr.scale;
  let hand = null;
  for (const src of session.inputSources) {
    if (src.handedness !== "right" || !src.gripSpace) continue;
    const gp = frame.getPose(src.gripSpace, vr.refSpace);
    if (gp) {
      const p = gp.transform.position;
      const q = gp.transform.orientation;
      hand = [p.x, p.y, p.z];
      msg.hand_q = [q.x, q.y, q.z, q.w];
    }
    if (src.gamepad) {
      msg.trigger = Math.max(0, Math.min(1, src.gamepad.buttons[BUTTON.trigger]?.value || 0));
      msg.grip = Boolean(src.gamepad.buttons[BUTTON.squeeze]?.pressed);
      Object.assign(msg, vrButtons(src.gamepad));
    }
  }
  if (pose) msg.head = yawPitch(pose.transform.orientation);
  msg.hand = hand;
  msg.tracked = Boolean(pose && !pose.emulatedPosition); // the headset: lost, and everything holds
  vr.lastMessage = msg;
  vrSend(msg);
}

async function vrEnter() {
  if (vr.session) return vr.session.end();
  let session;
  try {
    session = await navigator.xr.requestSession("immersive-vr");
  } catch (e) {
    toast(`could not enter VR: ${e.message}`, true);
    return;
  }
  const canvas = $("vr-canvas");
  const gl = canvas.getContext("webgl", { xrCompatible: true, preserveDrawingBuffer: true });
  if (gl.makeXRCompatible) await gl.makeXRCompatible();
  session.updateRenderState({ baseLayer: new XRWebGLLayer(session, gl) });
  vr.refSpace = await session.requestReferenceSpace("local");
  vr.gl = gl;
  vr.program = vrProgram(gl);
  vr.texture = vr.program.texture;
  vr.session = session;
  vr.frames = vr.images = 0;
  vr.lastFrame = -1;
  vr.haveImage = false;
  session.addEventListener("end", () => {
    vr.session = null;
    vrSend({ active: false }); // the hand holds at once (the server would also stop on silence)
    $("btn-vr").textContent = "Enter VR";
    vrOffer();
  });
  $("btn-vr").textContent = "Exit VR";
  session.requestAnimationFrame(vrFrame);
  vrFetchLoop();
}

$("btn-vr").addEventListener("click", vrEnter);
$("vr-scale").addEventListener("input", () => {
  vr.scale = Number($("vr-scale").value) / 100;
  $("vr-scale-value").textContent = `${vr.scale.toFixed(1)}×`;
});
setInterval(vrOffer, 1000);
