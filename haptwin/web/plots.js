// haptwin console: streaming time-series plots (uPlot, vendored in /web).
// Each plot keeps the last WINDOW_S seconds of the stream in columns, autoscales its
// y axis, shows in its legend the values under the cursor, else the latest ones (click
// an entry to hide that series),
// zooms by dragging (double-click unzooms) and is redrawn at most REDRAW_HZ, not while
// paused or while the tab is hidden. `csvSnapshot` downloads what the buffers hold.
"use strict";
const WINDOW_S = 20;
const REDRAW_HZ = 10;
const JOINT_COLORS = ["#2563eb", "#dc2626", "#16a34a", "#9333ea", "#ea580c", "#0891b2", "#4b5563"];

const norm = (v) => Math.sqrt(v.reduce((a, x) => a + x * x, 0));
const joints = (label, pick) => JOINT_COLORS.map((stroke, j) => ({ label: `${label}${j + 1}`, stroke, pick: (s) => pick(s)[j] }));

// What is plotted: title, y unit, series (label, colour, how to read it from a message).
const PLOTS = [
  { id: "plot_error", title: "Torque error mean |τext,m + τext,s|", unit: "N·m",
    series: [{ label: "error", stroke: "#111827", pick: (s) => s.torque_error_nm }] },
  { id: "plot_master", title: "Master command per joint", unit: "N·m",
    series: joints("τm", (s) => s.master.tau_cmd) },
  { id: "plot_slave", title: "Slave external torque τJ − g per joint", unit: "N·m",
    series: joints("τs", (s) => s.slave.tau_ext) },
  { id: "plot_channels", title: "Master channels, norm", unit: "N·m", series: [
    { label: "real", stroke: "#2563eb", pick: (s) => norm(s.channels.real) },
    { label: "virtual", stroke: "#dc2626", pick: (s) => norm(s.channels.virtual) },
    { label: "mixed", stroke: "#16a34a", pick: (s) => norm(s.channels.mixed) }] },
  { id: "plot_lateness", title: "Loop lateness (late above 500 µs)", unit: "µs",
    series: [{ label: "lateness", stroke: "#ea580c", pick: (s) => s.loop.lateness_us }] },
];

const plots = {
  paused: false, dirty: false, lastDraw: 0, items: [],

  init(container) {
    const width = Math.max(300, container.clientWidth - 4);
    for (const spec of PLOTS) {
      const box = document.createElement("div");
      box.className = "plot";
      box.id = spec.id;
      container.appendChild(box);
      const data = [[], ...spec.series.map(() => [])];
      const chart = new uPlot({
        width, height: 120, title: `${spec.title} [${spec.unit}]`,
        // y: the data's range with a margin; a constant (a zero command) gets ±1 around
        // it, not uPlot's 0-100.
        scales: { x: { time: false }, y: { range: (u, min, max) => (min === max
          ? [min - 1, max + 1] : uPlot.rangeNum(min, max, 0.1, true)) } },
        cursor: { drag: { x: true, y: false, setScale: true } },
        legend: { live: true },
        series: [{ label: "t [s]", value: (u, v) => (v == null ? "–" : v.toFixed(2)) },
          ...spec.series.map((s) => ({ label: s.label, stroke: s.stroke, width: 1.25, points: { show: false },
            value: (u, v) => (v == null ? "–" : v.toFixed(3)) }))],
        axes: [{ label: "t [s]", labelSize: 14, size: 30 },
          { label: spec.unit, labelSize: 14, size: 52 }],
        hooks: { setSelect: [() => this.pause(true)] },  // a zoom holds the picture still
      }, data, box);
      box.querySelector(".u-over").addEventListener("dblclick", () => this.pause(false));
      this.items.push({ spec, chart, data });
    }
  },

  push(state) {
    if (state.t === undefined) return;
    const times = this.items[0].data[0];
    if (times.length && times[times.length - 1] === state.t) return;  // the same row again
    for (const item of this.items) {
      const cols = item.data;
      if (cols[0].length && cols[0][cols[0].length - 1] > state.t) cols.forEach((c) => { c.length = 0; });  // reset
      cols[0].push(state.t);
      item.spec.series.forEach((s, k) => cols[k + 1].push(s.pick(state)));
      const cut = cols[0].findIndex((t) => t >= state.t - WINDOW_S);
      if (cut > 0) cols.forEach((c) => c.splice(0, cut));
    }
    this.dirty = true;
    this.draw();
  },

  draw(force = false) {
    const now = performance.now();
    if (!force && (this.paused || document.hidden || !this.dirty || now - this.lastDraw < 1000 / REDRAW_HZ)) return;
    this.lastDraw = now;
    this.dirty = false;
    for (const item of this.items) {
      item.chart.setData(item.data);
      // Not hovered: the legend gives each series' latest value, not "–".
      const last = item.data[0].length - 1;
      if (last >= 0 && !(item.chart.cursor.left >= 0)) item.chart.setLegend({ idx: last });
    }
  },

  pause(on) {
    this.paused = on;
    $("plots_pause").textContent = on ? "resume" : "pause";
    $("plots_pause").classList.toggle("active", on);
    if (!on) this.draw(true);
  },

  // Every plot's buffered columns as one CSV file, joined on time.
  csvSnapshot() {
    const head = ["t_s"], rows = [];
    const base = this.items[0].data[0];
    for (const item of this.items) {
      item.spec.series.forEach((s) => head.push(`${item.spec.id.replace("plot_", "")}.${s.label}[${item.spec.unit}]`));
    }
    base.forEach((t, i) => {
      const row = [t];
      for (const item of this.items) item.data.slice(1).forEach((c) => row.push(c[i]));
      rows.push(row.join(","));
    });
    const csv = head.join(",") + "\n" + rows.join("\n") + "\n";
    const link = document.createElement("a");
    link.href = URL.createObjectURL(new Blob([csv], { type: "text/csv" }));
    link.download = `haptwin-plots-${new Date().toISOString().replace(/[:.]/g, "-")}.csv`;
    document.body.appendChild(link);
    link.click();
    link.remove();
    return csv;
  },
};
