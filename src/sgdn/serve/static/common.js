// What the viewer and the labeller share: messages, HTTP, the grasp geometry, zoom and pan.
//
// Conventions (sgdn's): x = column, y = row, in the image's pixels with pixel centres at
// integer coordinates; theta in radians, counter-clockwise on screen, unit vector
// (cos theta, -sin theta), pointing from the centre to the single finger (the apex).

export const $ = (id) => document.getElementById(id);
const SVG_NS = "http://www.w3.org/2000/svg";

// --- messages in the page -------------------------------------------------------------------

export function showMessage(text, kind = "error") {
  $("message-text").textContent = text;
  $("message").className = kind;
  $("message").hidden = false;
}

export function clearMessage() {
  $("message").hidden = true;
  $("message-text").textContent = "";
}

// --- HTTP: every failure becomes an Error whose message is the server's {"error"} -------------

export async function request(url, options = {}) {
  let response;
  try {
    response = await fetch(url, options);
  } catch (error) {
    throw new Error(`the server at ${location.host} cannot be reached (${error.message}): is sgdn still running?`);
  }
  let body = null;
  const text = await response.text();
  try {
    body = text ? JSON.parse(text) : null;
  } catch {
    body = null;
  }
  if (!response.ok) {
    const why = body && body.error ? body.error : `${response.status} ${response.statusText}`;
    const error = new Error(why);
    error.status = response.status;
    throw error;
  }
  return body;
}

// --- grasp geometry (sgdn.geometry.TriangleGrasp) ---------------------------------------------

export function direction(theta) {
  return [Math.cos(theta), -Math.sin(theta)];
}

// apex (single finger), the two base corners (two fingers), base midpoint
export function triangle(x, y, theta, width, base) {
  const [ux, uy] = direction(theta);
  const [nx, ny] = [uy, -ux]; // u turned +90 degrees on screen
  const h = width / 2;
  const apex = [x + ux * h, y + uy * h];
  const mid = [x - ux * h, y - uy * h];
  const d = base / 2;
  return { apex, corners: [[mid[0] + nx * d, mid[1] + ny * d], [mid[0] - nx * d, mid[1] - ny * d]], mid };
}

export const wrapAngle = (a) => ((a % (2 * Math.PI)) + 2 * Math.PI) % (2 * Math.PI);
export const degrees = (a) => (wrapAngle(a) * 180) / Math.PI;

export function svg(tag, attributes = {}, parent = null) {
  const node = document.createElementNS(SVG_NS, tag);
  for (const [key, value] of Object.entries(attributes)) node.setAttribute(key, value);
  if (parent) parent.appendChild(node);
  return node;
}

// One grasp as an SVG group: triangle, height line, fingers (apex red, base blue), centre.
// mode "two" adds the opposite triangle dashed, "any" a dashed circle.
export function graspGroup(parent, grasp, fingerRadius, classes = "") {
  const { x, y, theta, width, base } = grasp;
  const g = svg("g", { class: `grasp ${classes}`.trim() }, parent);
  for (const key of ["x", "y", "theta", "width", "base", "mode", "score"]) {
    if (grasp[key] !== undefined && grasp[key] !== null) g.dataset[key] = String(grasp[key]);
  }
  const t = triangle(x, y, theta, width, base);
  if (grasp.mode === "two") {
    const o = triangle(x, y, theta + Math.PI, width, base);
    svg("polygon", { class: "ghost", points: [o.apex, ...o.corners].map((p) => p.join(",")).join(" ") }, g);
  } else if (grasp.mode === "any") {
    svg("circle", { class: "ghost", cx: x, cy: y, r: Math.max(width / 2, 1) }, g);
  }
  svg("polygon", { class: "tri", points: [t.apex, ...t.corners].map((p) => p.join(",")).join(" ") }, g);
  svg("line", { class: "height", x1: t.mid[0], y1: t.mid[1], x2: t.apex[0], y2: t.apex[1] }, g);
  svg("circle", { class: "finger single", cx: t.apex[0], cy: t.apex[1], r: fingerRadius }, g);
  for (const c of t.corners) svg("circle", { class: "finger pair", cx: c[0], cy: c[1], r: fingerRadius }, g);
  svg("circle", { class: "centre", cx: x, cy: y, r: fingerRadius * 0.5 }, g);
  return g;
}

// --- images: size from the header before decoding, so a huge one is refused cheaply ---------

export async function headerSize(file) {
  const bytes = new Uint8Array(await file.slice(0, 256 * 1024).arrayBuffer());
  const view = new DataView(bytes.buffer);
  const ascii = (start, length) => String.fromCharCode(...bytes.slice(start, start + length));
  if (bytes.length >= 24 && bytes[0] === 0x89 && ascii(1, 3) === "PNG") {
    return { type: "png", width: view.getUint32(16), height: view.getUint32(20) };
  }
  if (bytes.length >= 4 && bytes[0] === 0xff && bytes[1] === 0xd8) {
    let at = 2;
    while (at + 9 < bytes.length) {
      if (bytes[at] !== 0xff) { at += 1; continue; }
      const marker = bytes[at + 1];
      if (marker === 0xd8 || marker === 0x01 || (marker >= 0xd0 && marker <= 0xd7)) { at += 2; continue; }
      const length = view.getUint16(at + 2);
      if (marker >= 0xc0 && marker <= 0xcf && ![0xc4, 0xc8, 0xcc].includes(marker)) {
        return { type: "jpeg", width: view.getUint16(at + 7), height: view.getUint16(at + 5) };
      }
      at += 2 + length;
    }
    return { type: "jpeg", width: null, height: null };
  }
  if (bytes.length >= 26 && ascii(0, 2) === "BM") {
    return { type: "bmp", width: Math.abs(view.getInt32(18, true)), height: Math.abs(view.getInt32(22, true)) };
  }
  if (bytes.length >= 10 && ascii(0, 3) === "GIF") {
    return { type: "gif", width: view.getUint16(6, true), height: view.getUint16(8, true) };
  }
  if (bytes.length >= 30 && ascii(0, 4) === "RIFF" && ascii(8, 4) === "WEBP") {
    return { type: "webp", width: null, height: null };
  }
  return { type: null, width: null, height: null };
}

export function checkPixels(name, width, height, limit) {
  if (width && height && width * height > limit) {
    return `${name} is ${width} × ${height} = ${Math.round((width * height) / 1e6)} MP, over the limit of ${Math.round(limit / 1e6)} MP: downscale it`;
  }
  return null;
}

// --- zoom and pan: a stage (image, overlays, SVG) inside a viewport ---------------------------

export class Stage {
  constructor(viewport, stage) {
    this.viewport = viewport;
    this.stage = stage;
    this.width = 0;
    this.height = 0;
    this.scale = 1;
    this.tx = 0;
    this.ty = 0;
    this.onchange = () => {};
  }

  setSize(width, height) {
    this.width = width;
    this.height = height;
    for (const child of this.stage.children) {
      if (child.tagName === "CANVAS") {
        if (child.width !== width || child.height !== height) { child.width = width; child.height = height; }
      } else {
        child.setAttribute("width", width);
        child.setAttribute("height", height);
      }
      child.style.width = `${width}px`;
      child.style.height = `${height}px`;
    }
    for (const node of this.stage.querySelectorAll("svg")) {
      node.setAttribute("viewBox", `-0.5 -0.5 ${width} ${height}`);
    }
    this.fit();
  }

  fit() {
    const box = this.viewport.getBoundingClientRect();
    if (!this.width || !box.width) return;
    this.scale = Math.min(box.width / this.width, box.height / this.height) * 0.96;
    this.tx = (box.width - this.width * this.scale) / 2;
    this.ty = (box.height - this.height * this.scale) / 2;
    this.apply();
  }

  apply() {
    this.stage.style.transform = `translate(${this.tx}px, ${this.ty}px) scale(${this.scale})`;
    this.onchange();
  }

  // client (page) coordinates <-> image coordinates (pixel centres at integers)
  toImage(clientX, clientY) {
    const box = this.viewport.getBoundingClientRect();
    return [(clientX - box.left - this.tx) / this.scale - 0.5, (clientY - box.top - this.ty) / this.scale - 0.5];
  }

  toClient(x, y) {
    const box = this.viewport.getBoundingClientRect();
    return [box.left + this.tx + (x + 0.5) * this.scale, box.top + this.ty + (y + 0.5) * this.scale];
  }

  zoomAt(factor, clientX, clientY) {
    const box = this.viewport.getBoundingClientRect();
    const px = clientX - box.left;
    const py = clientY - box.top;
    const scale = Math.min(64, Math.max(0.05, this.scale * factor));
    this.tx = px - ((px - this.tx) * scale) / this.scale;
    this.ty = py - ((py - this.ty) * scale) / this.scale;
    this.scale = scale;
    this.apply();
  }

  zoomCentre(factor) {
    const box = this.viewport.getBoundingClientRect();
    this.zoomAt(factor, box.left + box.width / 2, box.top + box.height / 2);
  }

  pan(dx, dy) {
    this.tx += dx;
    this.ty += dy;
    this.apply();
  }
}

// Drag with the middle or right button, or the left one while Space is held, to pan.
export function enablePanning(stage, isSpaceHeld) {
  const viewport = stage.viewport;
  let last = null;
  viewport.addEventListener("contextmenu", (event) => event.preventDefault());
  viewport.addEventListener("pointerdown", (event) => {
    if (event.button === 1 || event.button === 2 || (event.button === 0 && isSpaceHeld())) {
      last = [event.clientX, event.clientY];
      viewport.classList.add("panning");
      viewport.setPointerCapture(event.pointerId);
      event.stopImmediatePropagation();
      event.preventDefault();
    }
  }, true);
  viewport.addEventListener("pointermove", (event) => {
    if (!last) return;
    stage.pan(event.clientX - last[0], event.clientY - last[1]);
    last = [event.clientX, event.clientY];
    event.stopImmediatePropagation();
  }, true);
  const stop = (event) => {
    if (!last) return;
    last = null;
    viewport.classList.remove("panning");
    event.stopImmediatePropagation();
  };
  viewport.addEventListener("pointerup", stop, true);
  viewport.addEventListener("pointercancel", stop, true);
}

// keys that belong to the focused control (text fields; a slider's arrows, Home and End)
export function isTyping(event) {
  const target = event.target;
  const tag = target && target.tagName;
  if (tag === "INPUT" && target.type === "range") return /^(Arrow|Home|End|Page)/.test(event.key);
  return (tag === "INPUT" && !["checkbox", "file", "button"].includes(target.type)) || tag === "TEXTAREA";
}

export function helpTable(rows) {
  const table = document.createElement("table");
  for (const [keys, what] of rows) {
    const tr = table.insertRow();
    const k = tr.insertCell();
    for (const key of keys.split(" / ")) {
      const kbd = document.createElement("kbd");
      kbd.textContent = key;
      if (k.childNodes.length) k.append(" / ");
      k.append(kbd);
    }
    tr.insertCell().textContent = what;
  }
  return table;
}
