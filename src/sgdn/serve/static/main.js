// Which mode the page is in: /label is the labeller, anything else the viewer.

import { $, request, showMessage } from "./common.js";
import { startLabeller } from "./label.js";
import { startViewer } from "./view.js";

async function main() {
  const labelling = location.pathname.replace(/\/+$/, "") === "/label";
  let app;
  try {
    app = await request("/v1/app");
  } catch (error) {
    showMessage(`cannot reach the sgdn server: ${error.message}`);
    return;
  }
  $("tab-label").hidden = !app.labelling;
  $("tab-view").classList.toggle("active", !labelling);
  $("tab-label").classList.toggle("active", labelling);
  $("message-close").addEventListener("click", () => { $("message").hidden = true; });
  $("help-button").addEventListener("click", () => $("help").showModal());
  if (labelling) {
    $("label-mode").hidden = false;
    if (!app.labelling) {
      $("label-empty").textContent = "No labelling session.";
      showMessage("This server has no labelling session: start one with sgdn label --images DIR --out DIR", "info");
      return;
    }
    startLabeller(app);
  } else {
    $("view-mode").hidden = false;
    startViewer(app);
  }
  document.body.dataset.ready = "true";
}

main();
