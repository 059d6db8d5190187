// The labeller (sgdn label): draw triangle grasps and paint grasp regions on a folder of
// images; every change is saved (PUT /v1/label/images/{i}) and the server's label overlay
// replaces the preview. The document format is sgdn.label.document's.

import {
  $, Stage, clearMessage, degrees, enablePanning, graspGroup, helpTable, isTyping, request,
  showMessage, wrapAngle,
} from "./common.js";

const HELP = [
  ["G", "grasp tool: press at the centre, drag towards the single finger (θ); the drag sets ω"],
  ["B", "brush: paint grasp pixels with the current direction mode, θ and ω"],
  ["E", "eraser"],
  ["1 / 2 / 3", "one-way / two-way (θ and θ+π) / any direction (also changes the selected grasp)"],
  ["Wheel", "ω of the grasp being drawn or selected (brush: ω); Ctrl+wheel zooms"],
  [", / .", "ω − / + 2 px"],
  ["R / Shift+R", "θ + / − 5° (selected grasp, else the brush's)"],
  ["[ / ]", "brush radius − / +"],
  ["Click / Tab", "select a grasp / the next one"],
  ["Delete / Backspace", "delete the selected grasp"],
  ["Esc", "cancel the drawing, deselect, close messages"],
  ["Ctrl+Z / Ctrl+Shift+Z / Ctrl+Y", "undo / redo"],
  ["N / P", "next / previous image (Shift+N: next unlabelled)"],
  ["A", "assist: pre-fill from the geometric labeller or the model"],
  ["I", "import a label file (…Label.txt, cpos.txt, grasps.txt, Rectangles.txt)"],
  ["S / Ctrl+S", "save now (also accepts a pre-filled image as it is)"],
  ["O", "labelled pixels on / off"],
  ["+ / − / 0", "zoom in / out / fit"],
  ["Arrows / Space+drag / right drag", "pan"],
  ["?", "this help"],
];

const ROTATE_STEP = (5 * Math.PI) / 180;
const WIDTH_STEP = 2;

export function startLabeller(app) {
  const stage = new Stage($("label-viewport"), $("label-stage"));
  const state = {
    session: null, index: 0, image: null, doc: { base: null, items: [] }, history: [], future: [],
    selected: null, tool: "grasp", mode: "one", theta: 0, width: 40, radius: 4,
    drawing: null, space: false, saving: null, queued: false, dirty: false, lastSaved: null,
    coalesce: null, loading: false,
  };
  window.sgdn = { mode: "label", state, stage, toClient: (x, y) => stage.toClient(x, y) };
  $("help-body").replaceChildren(helpTable(HELP));
  enablePanning(stage, () => state.space);
  stage.onchange = () => renderGrasps();

  // --- the session and its images -----------------------------------------------------------

  async function start() {
    try {
      state.session = await request("/v1/label/session");
    } catch (error) {
      $("label-empty").textContent = "No labelling session.";
      return showMessage(`${error.message}. Start one with: sgdn label --images DIR --out DIR`);
    }
    $("base-value").textContent = `${fmt(state.session.gripper.base_px)} px`;
    state.width = Math.max(10, Math.round(state.session.gripper.base_px));
    $("assist-button").disabled = !state.session.assist;
    $("assist-button").title = state.session.assist ? `Pre-fill from the ${state.session.assist} assistant (A)` : "No assistant: start sgdn label with --assist (A)";
    const fromHash = Number(location.hash.slice(1));
    const index = Number.isInteger(fromHash) && fromHash >= 0 && fromHash < state.session.total ? fromHash : 0;
    updateControls();
    await openImage(index);
  }

  async function openImage(index) {
    if (index < 0 || index >= state.session.total) return;
    await flushSave();
    state.loading = true;
    state.index = index;
    history.replaceState(null, "", `#${index}`);
    state.image = null;
    state.doc = { base: null, items: [] };
    state.history = [];
    state.future = [];
    state.selected = null;
    state.drawing = null;
    state.dirty = false;
    $("label-svg").replaceChildren();
    $("label-overlay").removeAttribute("src");
    $("label-image").removeAttribute("src");
    const entry = state.session.images[index];
    $("image-name").textContent = `${index + 1} / ${state.session.total}: ${entry.name}`;
    $("label-empty").hidden = false;
    $("label-empty").textContent = `Loading ${entry.name}…`;
    updateProgress();
    try {
      const opened = await request(`/v1/label/images/${index}`);
      if (state.index !== index) return;
      await loadImage(`/v1/label/images/${index}/file`, opened.image_size);
      state.image = opened;
      state.doc = opened.document;
      showOverlay(opened.overlay, opened.stats);
      $("label-empty").hidden = true;
      const notes = opened.messages.join("\n");
      if (notes) showMessage(notes, opened.messages.some((m) => /not a label|cannot|changed/.test(m)) ? "error" : "info");
      else clearMessage();
      setSaveStatus(opened.saved ? "ok" : "pending", opened.saved ? "saved earlier" : prefillNote(opened.origin));
      renderGrasps();
    } catch (error) {
      if (state.index !== index) return;
      $("label-empty").textContent = `${entry.name} cannot be labelled.`;
      setSaveStatus("pending", "nothing to save");
      showMessage(`${error.message}\nPress N for the next image.`);
    } finally {
      state.loading = false;
      updateControls();
    }
  }

  function prefillNote(origin) {
    return {
      data: "pre-filled from --data: not saved yet (change it, or press S to keep it as is)",
      assist: "pre-filled by the assistant: not saved yet (correct it, or press S to keep it)",
      "label-file": "loaded the label file: not saved yet",
      empty: "nothing drawn yet",
    }[origin] || "not saved yet";
  }

  function loadImage(url, size) {
    return new Promise((resolve, reject) => {
      const img = $("label-image");
      img.onload = () => {
        if (img.naturalWidth !== size.width || img.naturalHeight !== size.height) {
          reject(new Error(`the browser decodes the image as ${img.naturalWidth} × ${img.naturalHeight}, sgdn as ${size.width} × ${size.height}: labels would not line up`));
          return;
        }
        stage.setSize(size.width, size.height);
        resolve();
      };
      img.onerror = () => reject(new Error("the browser cannot display this image"));
      img.src = `${url}?t=${Date.now()}`;
    });
  }

  function showOverlay(dataUrl, stats) {
    $("label-overlay").src = dataUrl;
    $("label-overlay").hidden = !$("overlay-toggle").checked;
    $("label-stats").textContent = `${stats.pixels} labelled pixels (one-way ${stats.one}, two-way ${stats.two}, any ${stats.any})`;
    $("label-stats").dataset.pixels = String(stats.pixels);
    clearPreview();
  }

  // --- changes, undo and redo, saving ----------------------------------------------------------

  function change(doc, coalesceKey = null) {
    if (!state.image) return;
    const now = performance.now();
    const merge = coalesceKey && state.coalesce && state.coalesce.key === coalesceKey && now - state.coalesce.at < 800;
    if (!merge) state.history.push(state.doc);
    state.coalesce = coalesceKey ? { key: coalesceKey, at: now } : null;
    state.future = [];
    state.doc = doc;
    afterChange();
  }

  function afterChange() {
    state.dirty = true;
    renderGrasps();
    updateControls();
    save();
  }

  function undo() {
    if (!state.history.length) return;
    state.future.push(state.doc);
    state.doc = state.history.pop();
    state.selected = null;
    state.coalesce = null;
    afterChange();
  }

  function redo() {
    if (!state.future.length) return;
    state.history.push(state.doc);
    state.doc = state.future.pop();
    state.selected = null;
    state.coalesce = null;
    afterChange();
  }

  function save() {
    if (!state.image) return Promise.resolve();
    if (state.saving) { state.queued = true; return state.saving; }
    const index = state.index;
    const doc = state.doc;
    setSaveStatus("pending", "saving…");
    state.saving = (async () => {
      try {
        const saved = await request(`/v1/label/images/${index}`, {
          method: "PUT", headers: { "Content-Type": "application/json" }, body: JSON.stringify(doc),
        });
        if (state.index === index && state.doc === doc) {
          state.dirty = false;
          showOverlay(saved.overlay, saved.stats);
        }
        state.session.images[index].labelled = saved.stats.pixels > 0;
        state.session.labelled = saved.labelled;
        updateProgress();
        state.lastSaved = new Date();
        if (saved.messages.length) showMessage(saved.messages.join("\n"), "info");
        if (state.index === index) setSaveStatus("ok", `saved ${state.lastSaved.toLocaleTimeString()} · ${saved.files[0]}`);
      } catch (error) {
        setSaveStatus("error", `NOT SAVED: ${error.message}`);
        showMessage(`Not saved: ${error.message}\nYour drawing is still here; the next change (or S) tries again.`);
      } finally {
        state.saving = null;
        if (state.queued) { state.queued = false; if (state.index === index) save(); }
      }
    })();
    return state.saving;
  }

  async function flushSave() {
    while (state.saving) await state.saving;
    if (state.dirty && state.image) await save();
  }

  function setSaveStatus(kind, text) {
    $("save-status").className = `save-status ${kind}`;
    $("save-status").textContent = text;
  }

  window.addEventListener("beforeunload", (event) => {
    if (state.saving || state.dirty) { event.preventDefault(); event.returnValue = ""; }
  });

  // --- the grasps in SVG -------------------------------------------------------------------

  function renderGrasps() {
    const layer = $("label-svg");
    layer.replaceChildren();
    if (!state.image) return;
    const radius = Math.max(1.5, 4 / stage.scale);
    state.doc.items.forEach((item, index) => {
      if (item.kind !== "grasp") return;
      const g = graspGroup(layer, { ...item, base: item.jaw }, radius, index === state.selected ? "selected" : "");
      g.dataset.index = String(index);
    });
    if (state.drawing && state.drawing.kind === "grasp") {
      const d = state.drawing;
      graspGroup(layer, { x: d.x, y: d.y, theta: d.theta, width: d.width, mode: state.mode, base: state.session.gripper.base_px }, radius, "drawing");
    }
    layer.dataset.grasps = String(state.doc.items.filter((i) => i.kind === "grasp").length);
  }

  function updateControls() {
    for (const button of document.querySelectorAll("#tools button")) button.classList.toggle("active", button.dataset.tool === state.tool);
    for (const button of document.querySelectorAll("#modes button")) button.classList.toggle("active", button.dataset.mode === state.mode);
    const selected = selectedGrasp();
    $("theta-value").textContent = `${degrees(selected ? selected.theta : state.theta).toFixed(1)}°`;
    $("width-value").textContent = `${fmt(selected ? selected.width : state.width)} px`;
    $("radius-value").textContent = `${fmt(state.radius)} px`;
    $("undo-button").disabled = !state.history.length;
    $("redo-button").disabled = !state.future.length;
    $("delete-button").disabled = selected === null;
    $("prev-button").disabled = !state.session || state.index === 0;
    $("next-button").disabled = !state.session || state.index >= state.session.total - 1;
    $("label-viewport").className = `viewport tool-${state.tool}`;
  }

  function updateProgress() {
    const { labelled, total } = state.session;
    $("progress-text").textContent = `${labelled} / ${total} labelled`;
    $("progress-bar").max = total;
    $("progress-bar").value = labelled;
  }

  const fmt = (v) => (Math.round(v * 10) / 10).toString();

  function selectedGrasp() {
    const item = state.selected !== null ? state.doc.items[state.selected] : null;
    return item && item.kind === "grasp" ? item : null;
  }

  function replaceSelected(fields, coalesceKey) {
    const grasp = selectedGrasp();
    if (!grasp) return false;
    const items = state.doc.items.slice();
    items[state.selected] = { ...grasp, ...fields };
    change({ ...state.doc, items }, coalesceKey);
    return true;
  }

  // --- drawing with the mouse -----------------------------------------------------------------

  const viewport = $("label-viewport");
  viewport.addEventListener("pointerdown", (event) => {
    if (event.button !== 0 || !state.image) return;
    viewport.focus();
    viewport.setPointerCapture(event.pointerId);
    const [x, y] = stage.toImage(event.clientX, event.clientY);
    if (state.tool === "grasp") {
      state.drawing = { kind: "grasp", x, y, theta: state.theta, width: 0, fixedWidth: null, clientX: event.clientX, clientY: event.clientY };
    } else {
      state.drawing = { kind: state.tool, points: [[x, y]] };
      paintPreview();
    }
  });

  viewport.addEventListener("pointermove", (event) => {
    const [x, y] = stage.toImage(event.clientX, event.clientY);
    $("label-readout").textContent = `x ${x.toFixed(1)}  y ${y.toFixed(1)}`;
    const d = state.drawing;
    if (!d) return;
    if (d.kind === "grasp") {
      const dx = x - d.x;
      const dy = y - d.y;
      if (Math.hypot(dx, dy) > 0) d.theta = wrapAngle(Math.atan2(-dy, dx));
      d.width = d.fixedWidth ?? 2 * Math.hypot(dx, dy);
      $("theta-value").textContent = `${degrees(d.theta).toFixed(1)}°`;
      $("width-value").textContent = `${fmt(d.width)} px`;
      renderGrasps();
    } else {
      const last = d.points[d.points.length - 1];
      if (Math.hypot(x - last[0], y - last[1]) >= 0.5) {
        d.points.push([x, y]);
        paintPreview();
      }
    }
  });

  viewport.addEventListener("pointerup", (event) => {
    const d = state.drawing;
    if (!d || event.button !== 0) return;
    state.drawing = null;
    if (d.kind === "grasp") {
      const moved = Math.hypot(event.clientX - d.clientX, event.clientY - d.clientY);
      if (moved < 4 && d.fixedWidth === null) {
        select(graspAt(d.x, d.y));
        return;
      }
      const grasp = { kind: "grasp", x: d.x, y: d.y, theta: d.theta, width: d.width, mode: state.mode, jaw: state.session.gripper.base_px };
      state.theta = d.theta;
      state.width = d.width;
      state.selected = state.doc.items.length;
      change({ ...state.doc, items: [...state.doc.items, grasp] });
    } else {
      const stroke = d.kind === "erase"
        ? { kind: "erase", points: d.points, radius: state.radius }
        : { kind: "paint", points: d.points, radius: state.radius, mode: state.mode, theta: state.theta, width: state.width };
      change({ ...state.doc, items: [...state.doc.items, stroke] });
    }
  });

  viewport.addEventListener("wheel", (event) => {
    event.preventDefault();
    const steps = -Math.sign(event.deltaY);
    if (event.ctrlKey || event.metaKey) {
      stage.zoomAt(Math.exp(-event.deltaY / 300), event.clientX, event.clientY);
      return;
    }
    const d = state.drawing;
    if (d && d.kind === "grasp") {
      d.fixedWidth = Math.max(0, (d.fixedWidth ?? d.width) + steps * WIDTH_STEP);
      d.width = d.fixedWidth;
      $("width-value").textContent = `${fmt(d.width)} px`;
      renderGrasps();
    } else if (selectedGrasp()) {
      adjustWidth(steps * WIDTH_STEP);
    } else if (state.tool !== "grasp") {
      state.width = Math.max(0, state.width + steps * WIDTH_STEP);
      updateControls();
    } else {
      stage.zoomAt(Math.exp(-event.deltaY / 300), event.clientX, event.clientY);
    }
  }, { passive: false });

  function graspAt(x, y) {
    // the grasp whose triangle holds the point, else the nearest centre within 8 screen px
    let best = null;
    let bestDistance = 8 / stage.scale;
    state.doc.items.forEach((item, index) => {
      if (item.kind !== "grasp") return;
      const distance = Math.hypot(item.x - x, item.y - y);
      if (distance < bestDistance || (distance <= item.width / 2 && best === null)) {
        best = index;
        bestDistance = Math.min(bestDistance, distance);
      }
    });
    return best;
  }

  function select(index) {
    state.selected = index;
    const grasp = selectedGrasp();
    if (grasp) { state.mode = grasp.mode; state.theta = grasp.theta; state.width = grasp.width; }
    renderGrasps();
    updateControls();
  }

  function adjustWidth(delta) {
    const grasp = selectedGrasp();
    if (grasp) replaceSelected({ width: Math.max(0, grasp.width + delta) }, `width-${state.selected}`);
    else state.width = Math.max(0, state.width + delta);
    updateControls();
  }

  function rotate(delta) {
    const grasp = selectedGrasp();
    if (grasp) replaceSelected({ theta: wrapAngle(grasp.theta + delta) }, `theta-${state.selected}`);
    else state.theta = wrapAngle(state.theta + delta);
    updateControls();
  }

  function setMode(mode) {
    state.mode = mode;
    const grasp = selectedGrasp();
    if (grasp && grasp.mode !== mode) replaceSelected({ mode });
    updateControls();
    renderGrasps();
  }

  function setTool(tool) {
    state.tool = tool;
    state.drawing = null;
    updateControls();
    renderGrasps();
  }

  function deleteSelected() {
    if (!selectedGrasp()) return;
    const items = state.doc.items.filter((_, index) => index !== state.selected);
    state.selected = null;
    change({ ...state.doc, items });
  }

  function cycleSelection() {
    const grasps = state.doc.items.map((item, index) => (item.kind === "grasp" ? index : -1)).filter((i) => i >= 0);
    if (!grasps.length) return;
    const next = grasps.find((i) => i > (state.selected ?? -1));
    select(next ?? grasps[0]);
  }

  // the stroke being painted, at the image's resolution (the server's overlay replaces it)
  function paintPreview() {
    const canvas = $("label-preview");
    const ctx = canvas.getContext("2d");
    const d = state.drawing;
    if (!d || d.kind === "grasp") return;
    ctx.lineCap = "round";
    ctx.lineJoin = "round";
    ctx.lineWidth = 2 * state.radius;
    const colour = d.kind === "erase" ? "rgb(0 0 0 / 0.55)" : getComputedStyle(document.documentElement).getPropertyValue(`--${state.mode}`);
    ctx.strokeStyle = colour;
    ctx.fillStyle = colour;
    ctx.globalAlpha = 0.6;
    const points = d.points.map(([x, y]) => [x + 0.5, y + 0.5]);
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    ctx.beginPath();
    if (points.length === 1) {
      ctx.arc(points[0][0], points[0][1], state.radius, 0, 2 * Math.PI);
      ctx.fill();
    } else {
      ctx.moveTo(...points[0]);
      for (const p of points.slice(1)) ctx.lineTo(...p);
      ctx.stroke();
    }
  }

  function clearPreview() {
    const canvas = $("label-preview");
    canvas.getContext("2d").clearRect(0, 0, canvas.width, canvas.height);
  }

  // --- assist and import ----------------------------------------------------------------------

  async function assist() {
    if (!state.image || !state.session.assist) {
      return showMessage("No assistant: start sgdn label with --assist geometric or --assist CKPT", "info");
    }
    setSaveStatus("pending", "asking the assistant…");
    try {
      applyProposal(await request(`/v1/label/images/${state.index}/assist`, { method: "POST" }), true);
    } catch (error) {
      showMessage(error.message);
      setSaveStatus("pending", "the assistant gave nothing; nothing changed");
    }
  }

  async function importFile(file) {
    if (!state.image) return;
    const form = new FormData();
    form.append("file", file, file.name);
    try {
      applyProposal(await request(`/v1/label/images/${state.index}/import`, { method: "POST", body: form }), false);
    } catch (error) {
      showMessage(`${error.message}`);
    } finally {
      $("import-input").value = "";
    }
  }

  function applyProposal(proposal, replaceBase) {
    const doc = { ...state.doc, items: [...state.doc.items, ...(proposal.items || [])] };
    if (proposal.base) doc.base = replaceBase || !doc.base ? proposal.base : doc.base + proposal.base;
    showMessage(proposal.message, "info");
    change(doc);
  }

  // --- controls and keys ----------------------------------------------------------------------

  for (const button of document.querySelectorAll("#tools button")) button.addEventListener("click", () => setTool(button.dataset.tool));
  for (const button of document.querySelectorAll("#modes button")) button.addEventListener("click", () => setMode(button.dataset.mode));
  $("prev-button").addEventListener("click", () => openImage(state.index - 1));
  $("next-button").addEventListener("click", () => openImage(state.index + 1));
  $("undo-button").addEventListener("click", undo);
  $("redo-button").addEventListener("click", redo);
  $("delete-button").addEventListener("click", deleteSelected);
  $("assist-button").addEventListener("click", assist);
  $("save-button").addEventListener("click", () => save());
  $("import-input").addEventListener("change", () => { const f = $("import-input").files[0]; if (f) importFile(f); });
  $("overlay-toggle").addEventListener("change", () => { $("label-overlay").hidden = !$("overlay-toggle").checked; });
  window.addEventListener("resize", () => stage.fit());

  function nextUnlabelled() {
    const images = state.session.images;
    for (let k = 1; k <= images.length; k++) {
      const index = (state.index + k) % images.length;
      if (!images[index].labelled) return openImage(index);
    }
    showMessage("every image is labelled", "info");
  }

  document.addEventListener("keyup", (event) => { if (event.key === " ") state.space = false; });
  document.addEventListener("keydown", (event) => {
    if (isTyping(event)) return;
    const key = event.key;
    const ctrl = event.ctrlKey || event.metaKey;
    if (ctrl) {
      const lower = key.toLowerCase();
      if (lower === "z" && !event.shiftKey) { event.preventDefault(); undo(); }
      else if ((lower === "z" && event.shiftKey) || lower === "y") { event.preventDefault(); redo(); }
      else if (lower === "s") { event.preventDefault(); save(); }
      return;
    }
    if (event.altKey) return;
    const actions = {
      g: () => setTool("grasp"), b: () => setTool("paint"), e: () => setTool("erase"),
      1: () => setMode("one"), 2: () => setMode("two"), 3: () => setMode("any"),
      ",": () => adjustWidth(-WIDTH_STEP), ".": () => adjustWidth(WIDTH_STEP),
      r: () => rotate(event.shiftKey ? -ROTATE_STEP : ROTATE_STEP),
      "[": () => { state.radius = Math.max(0.5, state.radius - 1); updateControls(); },
      "]": () => { state.radius = Math.min(100, state.radius + 1); updateControls(); },
      Tab: cycleSelection, Delete: deleteSelected, Backspace: deleteSelected,
      Escape: () => { state.drawing = null; clearPreview(); select(null); clearMessage(); },
      n: () => (event.shiftKey ? nextUnlabelled() : openImage(state.index + 1)),
      PageDown: () => openImage(state.index + 1),
      p: () => openImage(state.index - 1), PageUp: () => openImage(state.index - 1),
      a: assist, i: () => $("import-input").click(), s: () => save(),
      o: () => { $("overlay-toggle").checked = !$("overlay-toggle").checked; $("label-overlay").hidden = !$("overlay-toggle").checked; },
      "+": () => stage.zoomCentre(1.25), "=": () => stage.zoomCentre(1.25), "-": () => stage.zoomCentre(0.8),
      0: () => stage.fit(),
      ArrowLeft: () => stage.pan(40, 0), ArrowRight: () => stage.pan(-40, 0),
      ArrowUp: () => stage.pan(0, 40), ArrowDown: () => stage.pan(0, -40),
      " ": () => { state.space = true; },
      "?": () => $("help").showModal(),
    };
    const action = actions[key.length === 1 ? key.toLowerCase() : key];
    if (action) { event.preventDefault(); action(); }
  });

  start();
}
