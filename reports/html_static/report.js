// Sortable tables and in-page Rerun replays of the quadmimic HTML report.
"use strict";

// A cell's sort key: its first number ("74 % / 16 %" -> 74, "4.0 / 4 s" -> 4), else its text.
function sortKey(cell) {
  const text = cell.textContent.trim();
  const number = text.match(/^[-+]?\d*\.?\d+(?:e[-+]?\d+)?/i);
  return number ? parseFloat(number[0]) : text.toLowerCase();
}

function makeSortable(table) {
  const headers = table.querySelectorAll("thead th");
  headers.forEach((th, column) => {
    th.tabIndex = 0;
    th.title = "sort by this column";
    const sort = () => {
      const ascending = th.getAttribute("aria-sort") !== "ascending";
      headers.forEach((other) => other.removeAttribute("aria-sort"));
      th.setAttribute("aria-sort", ascending ? "ascending" : "descending");
      const body = table.tBodies[0];
      const rows = Array.from(body.rows);
      rows.sort((a, b) => {
        const x = sortKey(a.cells[column]);
        const y = sortKey(b.cells[column]);
        // Numbers before text, so a "–" cell sorts last either way.
        const order = typeof x === typeof y ? (x < y ? -1 : x > y ? 1 : 0)
          : typeof x === "number" ? -1 : 1;
        return ascending ? order : -order;
      });
      rows.forEach((row) => body.appendChild(row));
    };
    th.addEventListener("click", sort);
    th.addEventListener("keydown", (e) => { if (e.key === "Enter") sort(); });
  });
}

function viewerUrl(rrd) {
  const viewer = document.querySelector("main").dataset.viewer;
  const url = new URL(viewer, location.href);
  url.searchParams.append("url", new URL(rrd, location.href).href);
  url.searchParams.set("hide_welcome_screen", "");
  url.searchParams.set("persist", "0");
  // The page's own ?renderer=webgl (software GL, e.g. a headless browser) reaches the viewer.
  const renderer = new URLSearchParams(location.search).get("renderer");
  if (renderer) url.searchParams.set("renderer", renderer);
  return url.href;
}

function toggleReplay(button) {
  const slot = document.getElementById(button.dataset.slot);
  if (slot.firstChild) {
    slot.replaceChildren();
    button.textContent = "▶ replay here";
    return;
  }
  button.textContent = "■ close replay";
  if (location.protocol === "file:") {
    // Browsers refuse a file:// page's fetch of the viewer's wasm and of the .rrd.
    const note = document.createElement("p");
    note.className = "note";
    note.textContent = "Replays need this folder served over HTTP (browsers block the " +
      "viewer's downloads from file://): run `bench report serve DIR` and open the address " +
      "it prints, or open " + button.dataset.rrd + " with `rerun`.";
    slot.appendChild(note);
    return;
  }
  const frame = document.createElement("iframe");
  frame.className = "rerun-viewer";
  frame.title = "Rerun viewer: " + button.dataset.rrd;
  frame.src = viewerUrl(button.dataset.rrd);
  slot.appendChild(frame);
}

document.querySelectorAll("table.sortable").forEach(makeSortable);
document.querySelectorAll("button.replay").forEach((button) => {
  button.addEventListener("click", () => toggleReplay(button));
});
