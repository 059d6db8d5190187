// The viewer: an image (file, drop or webcam) to POST /v1/detect, its triangles in SVG and
// the network's confidence map as a heat overlay on a canvas.

import {
  $, Stage, checkPixels, clearMessage, degrees, direction, enablePanning, graspGroup,
  headerSize, helpTable, isTyping, request, showMessage,
} from "./common.js";

const HELP = [
  ["Drop / click the panel", "load an image (PNG, JPEG, or anything the browser reads)"],
  ["C", "webcam on / off"],
  ["H", "heat map on / off"],
  ["↑ / ↓", "top-k + / −"],
  ["[ / ]", "threshold − / +"],
  ["D", "download the JSON"],
  ["Wheel / + / −", "zoom; 0 fits the image"],
  ["Right or middle drag / arrows", "pan"],
  ["?", "this help"],
];

export function startViewer(app) {
  const state = { file: null, name: "", blob: null, answer: null, maps: null, width: 0, height: 0, busy: false, again: false, againLoads: 0, camera: null, loads: 0 };
  const stage = new Stage($("view-viewport"), $("view-stage"));
  window.sgdn = { mode: "view", state, stage, toClient: (x, y) => stage.toClient(x, y) };
  $("help-body").replaceChildren(helpTable(HELP));
  enablePanning(stage, () => false);
  const limit = app.max_image_pixels;

  if (!app.model) {
    showMessage("No model is loaded, so nothing can be detected: start sgdn serve --checkpoint CKPT (or sgdn label --assist CKPT).", "info");
  } else {
    $("model-name").textContent = `${app.model.name} · k=${app.model.num_angle_bins} · ${app.model.input_size} px · d=${app.model.gripper_base_px} px`;
    $("threshold").value = app.model.confidence_threshold;
  }
  const showValues = () => {
    $("topk-value").textContent = $("topk").value;
    $("threshold-value").textContent = Number($("threshold").value).toFixed(2);
  };
  showValues();

  // --- loading an image -----------------------------------------------------------------------

  async function loadFile(file) {
    stopCamera();
    state.loads += 1; // a detection still running for an earlier image must not clear this load's message
    clearMessage();
    const name = file.name || "image";
    const header = await headerSize(file);
    const tooLarge = checkPixels(name, header.width, header.height, limit);
    if (tooLarge) return showMessage(tooLarge);
    let bitmap;
    try {
      bitmap = await createImageBitmap(file);
    } catch {
      return showMessage(`${name} is not an image the browser can read (expected PNG or JPEG): nothing was loaded`);
    }
    const tooLargeDecoded = checkPixels(name, bitmap.width, bitmap.height, limit);
    if (tooLargeDecoded) return showMessage(tooLargeDecoded);
    // the service takes PNG and JPEG as they are; other formats go as a PNG of the decoded pixels
    const blob = header.type === "png" || header.type === "jpeg" ? file : await toPng(bitmap);
    show(bitmap, name, blob);
    await detect();
  }

  function show(bitmap, name, blob) {
    state.name = name;
    state.blob = blob;
    if (state.width !== bitmap.width || state.height !== bitmap.height) {
      state.width = bitmap.width;
      state.height = bitmap.height;
      stage.setSize(bitmap.width, bitmap.height);
    }
    $("view-image").getContext("2d").drawImage(bitmap, 0, 0);
    $("view-empty").hidden = true;
  }

  async function toPng(source) {
    const canvas = new OffscreenCanvas(source.width || source.videoWidth, source.height || source.videoHeight);
    canvas.getContext("2d").drawImage(source, 0, 0);
    return canvas.convertToBlob({ type: "image/png" });
  }

  // --- detection --------------------------------------------------------------------------------

  // `loads`: the load this detection was asked for in; a message of a later load stays (a
  // detection asked for while another ran starts later, but keeps the count it was asked with)
  async function detect(loads = state.loads) {
    if (!state.blob || !app.model) return;
    if (state.busy) { state.again = true; state.againLoads = loads; return; }
    state.busy = true;
    try {
      const form = new FormData();
      form.append("image", state.blob, state.name);
      form.append("top_k", $("topk").value);
      form.append("threshold", $("threshold").value);
      form.append("maps", "true");
      const depth = $("depth-input").files[0];
      const intrinsics = $("intrinsics-input").value.trim();
      if (depth || intrinsics) {
        if (!(depth && intrinsics)) throw new Error("7D poses need both a depth file and the intrinsics (fx fy cx cy)");
        form.append("depth", depth, depth.name);
        form.append("intrinsics", intrinsicsJson(intrinsics));
      }
      const answer = await request("/v1/detect", { method: "POST", body: form });
      state.answer = answer;
      state.maps = decodeMaps(answer.maps);
      render();
      if (!state.camera && loads === state.loads) clearMessage();
    } catch (error) {
      showMessage(`${state.name}: ${error.message}`);
    } finally {
      state.busy = false;
      if (state.again) { state.again = false; detect(state.againLoads); }
    }
  }

  function intrinsicsJson(text) {
    if (text.startsWith("{") || text.startsWith("[")) return text;
    const numbers = text.split(/[\s,]+/).map(Number);
    if (numbers.length !== 4 || numbers.some((n) => !Number.isFinite(n))) {
      throw new Error(`intrinsics must be four numbers fx fy cx cy (or JSON), got ${JSON.stringify(text)}`);
    }
    const [fx, fy, cx, cy] = numbers;
    return JSON.stringify({ fx, fy, cx, cy });
  }

  function decodeMaps(maps) {
    if (!maps) return null;
    const decode = (b64) => {
      const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
      return new Float32Array(bytes.buffer);
    };
    return { height: maps.height, width: maps.width, confidence: decode(maps.confidence), angle: decode(maps.angle), widthPx: decode(maps.width_px) };
  }

  // --- drawing ----------------------------------------------------------------------------------

  function render() {
    const answer = state.answer;
    const layer = $("view-svg");
    layer.replaceChildren();
    const list = $("grasp-list");
    list.replaceChildren();
    if (!answer) return;
    const radius = Math.max(2, Math.min(state.width, state.height) / 120);
    answer.grasps.forEach((grasp, rank) => {
      const g = graspGroup(layer, { ...grasp, mode: "one" }, radius, rank === 0 ? "best" : "");
      g.dataset.rank = String(rank);
      const label = document.createElementNS("http://www.w3.org/2000/svg", "text");
      label.setAttribute("class", "rank");
      label.setAttribute("x", grasp.x + radius * 1.5);
      label.setAttribute("y", grasp.y - radius * 1.5);
      label.textContent = String(rank + 1);
      g.appendChild(label);
      const item = document.createElement("li");
      if (rank === 0) item.className = "best";
      const pose = answer.poses && answer.poses[rank];
      const where = pose ? ` · z ${pose.position[2].toFixed(3)} m` : "";
      item.textContent = `p ${grasp.score.toFixed(3)} · (${grasp.x.toFixed(1)}, ${grasp.y.toFixed(1)}) · θ ${degrees(grasp.theta).toFixed(1)}° · ω ${grasp.width.toFixed(1)} px${where}`;
      list.appendChild(item);
    });
    if (answer.no_grasp) {
      const item = document.createElement("li");
      item.textContent = `no grasp above the threshold ${Number($("threshold").value).toFixed(2)}`;
      list.appendChild(item);
    }
    layer.dataset.grasps = String(answer.grasps.length);
    drawHeat();
    $("download-button").disabled = false;
  }

  function drawHeat() {
    const canvas = $("view-heat");
    const ctx = canvas.getContext("2d");
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    canvas.dataset.drawn = "false";
    if (!state.maps || !$("heat-toggle").checked) return;
    const { width, height, confidence } = state.maps;
    const pixels = new ImageData(width, height);
    for (let i = 0; i < confidence.length; i++) {
      const [r, g, b] = heatColour(confidence[i]);
      pixels.data.set([r, g, b, Math.round(40 + 170 * confidence[i])], i * 4);
    }
    const map = new OffscreenCanvas(width, height);
    map.getContext("2d").putImageData(pixels, 0, 0);
    // network-input pixels -> image pixels: the inverse of the answer's affine (2 x 3)
    const [[a, b, c], [d, e, f]] = state.answer.affine;
    const det = a * e - b * d;
    const inv = [e / det, -b / det, (b * f - c * e) / det, -d / det, a / det, (c * d - a * f) / det];
    // canvas pixel (i, j) has its centre at image (i, j) + 0.5 in canvas space
    ctx.setTransform(inv[0], inv[3], inv[1], inv[4], inv[2] + 0.5, inv[5] + 0.5);
    ctx.imageSmoothingEnabled = true;
    ctx.drawImage(map, -0.5, -0.5);
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    canvas.dataset.drawn = "true";
  }

  function heatColour(p) {
    // dark blue -> cyan -> yellow -> red
    const stops = [[0, [20, 20, 120]], [0.35, [0, 180, 255]], [0.65, [255, 230, 0]], [1, [255, 40, 0]]];
    for (let k = 1; k < stops.length; k++) {
      if (p <= stops[k][0]) {
        const [p0, c0] = stops[k - 1];
        const [p1, c1] = stops[k];
        const t = (p - p0) / (p1 - p0);
        return c0.map((v, i) => Math.round(v + t * (c1[i] - v)));
      }
    }
    return stops[stops.length - 1][1];
  }

  // angle and width at the cursor, from the maps (network-input pixels -> image pixels)
  function readout(event) {
    if (!state.answer) return;
    const [x, y] = stage.toImage(event.clientX, event.clientY);
    if (x < -0.5 || y < -0.5 || x > state.width - 0.5 || y > state.height - 0.5) {
      $("readout").textContent = "Move over the image";
      return;
    }
    let text = `x ${x.toFixed(1)}  y ${y.toFixed(1)}`;
    if (state.maps) {
      const [[a, b, c], [d, e, f]] = state.answer.affine;
      const u = Math.round(a * x + b * y + c);
      const v = Math.round(d * x + e * y + f);
      const { width, height } = state.maps;
      if (u >= 0 && v >= 0 && u < width && v < height) {
        const i = v * width + u;
        // a direction in the network input, and the length of one input pixel, back in the image
        const det = a * e - b * d;
        const [dx, dy] = direction(state.maps.angle[i]);
        const ix = (e * dx - b * dy) / det;
        const iy = (-d * dx + a * dy) / det;
        const theta = Math.atan2(-iy, ix);
        const scale = Math.sqrt(Math.abs(det));
        text += `\np ${state.maps.confidence[i].toFixed(3)}  θ ${degrees(theta).toFixed(1)}°  ω ${(state.maps.widthPx[i] / scale).toFixed(1)} px`;
      } else {
        text += "\noutside the network's crop";
      }
    }
    $("readout").textContent = text;
  }

  function download() {
    if (!state.answer) return;
    const { maps, ...answer } = state.answer;
    const id = imageId(state.name);
    const data = { images: [{ id, grasps: answer.grasps }], source: state.name, detection: answer };
    const link = document.createElement("a");
    link.href = URL.createObjectURL(new Blob([JSON.stringify(data, null, 2)], { type: "application/json" }));
    link.download = `${id}.grasps.json`;
    link.click();
    setTimeout(() => URL.revokeObjectURL(link.href), 1000);
  }

  function imageId(name) {
    // sgdn.data.spec.image_id_of_file, for what a browser knows (the file name)
    let stem = name.replace(/\.[^.]*$/, "");
    if (stem.endsWith("_RGB") && stem.length > 4) stem = stem.slice(0, -4);
    else if (/^pcd\d{4}r$/.test(stem)) stem = stem.slice(0, -1);
    return stem;
  }

  // --- webcam ---------------------------------------------------------------------------------

  async function startCamera() {
    if (!app.model) return showMessage("no model is loaded: nothing to detect on the webcam");
    if (!navigator.mediaDevices || !navigator.mediaDevices.getUserMedia) {
      return showMessage("this browser gives no webcam to this page (it needs http://127.0.0.1 or https)");
    }
    let stream;
    try {
      stream = await navigator.mediaDevices.getUserMedia({ video: true, audio: false });
    } catch (error) {
      return showMessage(`no webcam: ${error.message}`);
    }
    const video = $("camera-video");
    video.srcObject = stream;
    video.hidden = false;
    await video.play();
    state.camera = { stream, frames: 0, started: performance.now() };
    $("camera-button").textContent = "Stop the webcam";
    $("camera-button").classList.add("active");
    clearMessage();
    cameraLoop();
  }

  async function cameraLoop() {
    const camera = state.camera;
    if (!camera) return;
    const video = $("camera-video");
    if (video.videoWidth) {
      const bitmap = await createImageBitmap(video);
      show(bitmap, "webcam.png", await toPng(bitmap));
      await detect();
      camera.frames += 1;
      const fps = (1000 * camera.frames) / (performance.now() - camera.started);
      $("model-name").dataset.fps = fps.toFixed(1);
    }
    if (state.camera === camera) requestAnimationFrame(cameraLoop);
  }

  function stopCamera() {
    if (!state.camera) return;
    for (const track of state.camera.stream.getTracks()) track.stop();
    state.camera = null;
    $("camera-video").hidden = true;
    $("camera-button").textContent = "Use the webcam";
    $("camera-button").classList.remove("active");
  }

  // --- events ---------------------------------------------------------------------------------

  $("file-input").addEventListener("change", () => {
    const file = $("file-input").files[0];
    if (file) loadFile(file);
  });
  for (const target of [document.body]) {
    target.addEventListener("dragover", (event) => { event.preventDefault(); $("drop").classList.add("over"); });
    target.addEventListener("dragleave", () => $("drop").classList.remove("over"));
    target.addEventListener("drop", (event) => {
      event.preventDefault();
      $("drop").classList.remove("over");
      const file = event.dataTransfer.files[0];
      if (file) loadFile(file);
    });
  }
  let timer = null;
  for (const id of ["topk", "threshold"]) {
    $(id).addEventListener("input", () => {
      showValues();
      clearTimeout(timer);
      const loads = state.loads;
      timer = setTimeout(() => detect(loads), 120);
    });
  }
  $("heat-toggle").addEventListener("change", drawHeat);
  $("download-button").addEventListener("click", download);
  $("camera-button").addEventListener("click", () => (state.camera ? stopCamera() : startCamera()));
  $("depth-input").addEventListener("change", () => detect());
  $("intrinsics-input").addEventListener("change", () => detect());
  $("view-viewport").addEventListener("pointermove", readout);
  $("view-viewport").addEventListener("wheel", (event) => {
    event.preventDefault();
    stage.zoomAt(Math.exp(-event.deltaY / 500), event.clientX, event.clientY);
  }, { passive: false });
  window.addEventListener("resize", () => stage.fit());

  const step = (id, delta) => {
    const input = $(id);
    input.value = String(Number(input.value) + delta);
    input.dispatchEvent(new Event("input"));
  };
  document.addEventListener("keydown", (event) => {
    if (isTyping(event) || event.ctrlKey || event.metaKey || event.altKey) return;
    const key = event.key;
    const actions = {
      c: () => $("camera-button").click(),
      h: () => { $("heat-toggle").checked = !$("heat-toggle").checked; drawHeat(); },
      d: download,
      ArrowUp: () => step("topk", 1),
      ArrowDown: () => step("topk", -1),
      "[": () => step("threshold", -0.05),
      "]": () => step("threshold", 0.05),
      "+": () => stage.zoomCentre(1.25),
      "=": () => stage.zoomCentre(1.25),
      "-": () => stage.zoomCentre(0.8),
      0: () => stage.fit(),
      ArrowLeft: () => stage.pan(40, 0),
      ArrowRight: () => stage.pan(-40, 0),
      "?": () => $("help").showModal(),
      Escape: clearMessage,
    };
    const action = actions[key.length === 1 ? key.toLowerCase() : key] || actions[key];
    if (action) { event.preventDefault(); action(); }
  });
}
