// The participant screen: the camera's frames, one long poll after another
// (GET /api/participant/frame.jpg?after=<last>&key=<key>), each shown as it comes.
"use strict";
(() => {
  const key = new URLSearchParams(location.search).get("key") || "";
  const img = document.getElementById("camera");
  const status = document.getElementById("status");
  let last = 0;
  let shown = null;
  window.participantFrames = 0; // frames shown (the browser test reads it)
  const pause = (ms) => new Promise((done) => setTimeout(done, ms));

  async function show(response) {
    last = Number(response.headers.get("X-Frame-Seq")) || last;
    const previous = shown;
    shown = URL.createObjectURL(await response.blob());
    img.src = shown;
    if (previous) URL.revokeObjectURL(previous);
    window.participantFrames += 1;
    status.textContent = "";
  }

  async function run() {
    for (;;) {
      const url = `/api/participant/frame.jpg?after=${last}&key=${encodeURIComponent(key)}`;
      try {
        const response = await fetch(url, { cache: "no-store" });
        if (response.status === 200) {
          await show(response);
          continue;
        }
        if (response.status === 204) continue; // no new frame yet: ask again
        const detail = (await response.json().catch(() => ({}))).detail;
        status.textContent = `no camera: ${detail || response.status}`;
      } catch (error) {
        status.textContent = `no camera: ${error}`;
      }
      await pause(1000);
    }
  }
  run();
})();
