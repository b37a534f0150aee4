// The towerbench leaderboard page: builds sortable, filterable tables and the per-trial detail view from
// the JSON embedded in index.html. Vanilla JavaScript, nothing loaded from the network.
(function () {
  "use strict";

  const SVG_NS = "http://www.w3.org/2000/svg"; // a namespace name, not a download
  const NA = "n/a";
  const data = JSON.parse(document.getElementById("towerbench-data").textContent);
  const filters = { planner: "", query: "" };
  const trialTables = [];

  // ------------------------------------------------------------------ helpers
  function el(tag, attrs, children) {
    const node = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === null || v === undefined || v === false) continue;
      if (k === "text") node.textContent = v;
      else node.setAttribute(k, v === true ? "" : String(v));
    }
    for (const c of children || []) node.append(c);
    return node;
  }

  function svgEl(tag, attrs) {
    const node = document.createElementNS(SVG_NS, tag);
    for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, String(v));
    return node;
  }

  function missing(v) {
    return v === null || v === undefined || (typeof v === "number" && !isFinite(v));
  }

  function fmt(v, digits) {
    if (missing(v)) return NA;
    if (typeof v === "boolean") return v ? "yes" : "no";
    if (typeof v === "number" && digits !== null && digits !== undefined) return v.toFixed(digits);
    if (typeof v === "object") return JSON.stringify(v);
    return String(v);
  }

  // Missing values sort last in both directions; numbers numerically; text by code point (locale-free,
  // so every browser gives the same order); ties keep the leaderboard order.
  function compare(a, b, dir) {
    const ma = missing(a);
    const mb = missing(b);
    if (ma || mb) return ma === mb ? 0 : ma ? 1 : -1;
    let c;
    if (typeof a === "number" && typeof b === "number") c = a - b;
    else {
      const sa = String(a);
      const sb = String(b);
      c = sa < sb ? -1 : sa > sb ? 1 : 0;
    }
    return dir === "descending" ? -c : c;
  }

  // ------------------------------------------------------------------ tables
  // A table of `rows` (objects) under `columns` ({key, title, digits}); `cell(row, col)` may override a
  // cell's text. Returns {table, items}: items pair each row object with its <tr>.
  function sortableTable(columns, rows, opts) {
    const options = opts || {};
    const head = el("tr");
    const body = el("tbody");
    const table = el("table", { class: "sortable" + (options.cls ? " " + options.cls : "") }, [
      el("thead", {}, [head]),
      body,
    ]);
    const items = rows.map((row, index) => {
      const tr = el("tr", { "data-planner": row.planner, "data-query": row.query_name });
      for (const col of columns) {
        const text = options.cell ? options.cell(row, col) : fmt(row[col.key], col.digits);
        const numeric = col.digits !== null && col.digits !== undefined;
        tr.append(el("td", { "data-col": col.key, class: numeric ? "num" : null, text: text }));
      }
      if (options.onclick) {
        tr.tabIndex = 0;
        tr.classList.add("clickable");
        tr.addEventListener("click", () => options.onclick(row));
        tr.addEventListener("keydown", (e) => {
          if (e.key === "Enter") options.onclick(row);
        });
      }
      body.append(tr);
      return { row: row, tr: tr, index: index };
    });
    columns.forEach((col) => {
      const button = el("button", { type: "button", text: col.title, title: "sort by " + col.title });
      const th = el("th", { "data-col": col.key, scope: "col", class: col.digits !== null ? "num" : null }, [button]);
      button.addEventListener("click", () => {
        const dir = th.getAttribute("aria-sort") === "ascending" ? "descending" : "ascending";
        for (const other of head.children) other.removeAttribute("aria-sort");
        th.setAttribute("aria-sort", dir);
        items
          .slice()
          .sort((x, y) => compare(x.row[col.key], y.row[col.key], dir) || x.index - y.index)
          .forEach((it) => body.append(it.tr));
      });
      head.append(th);
    });
    return { table: table, items: items };
  }

  function summaryCell(row, col) {
    if (row.is_reference && col.key.startsWith("p_")) return "—";
    return fmt(row[col.key], col.digits);
  }

  function applyFilters() {
    document.querySelectorAll("table.summary tbody tr").forEach((tr) => {
      tr.hidden = filters.planner !== "" && tr.dataset.planner !== filters.planner;
    });
    for (const t of trialTables) {
      let shown = 0;
      for (const it of t.items) {
        const hide =
          (filters.planner !== "" && it.row.planner !== filters.planner) ||
          (filters.query !== "" && it.row.query_name !== filters.query);
        it.tr.hidden = hide;
        if (!hide) shown += 1;
      }
      t.counter.textContent = shown + " of " + t.items.length + " trials shown";
    }
  }

  function select(id, label, values, key) {
    const s = el("select", { id: id }, [el("option", { value: "", text: "all" })]);
    for (const v of values) s.append(el("option", { value: v, text: v }));
    s.addEventListener("change", () => {
      filters[key] = s.value;
      applyFilters();
    });
    return el("label", { for: id }, [label + " ", s]);
  }

  // ------------------------------------------------------------------ plots (SVG)
  // A line plot of points [[x, y], ...] in a w×h box; `equal` keeps one scale on both axes (paths).
  function linePlot(points, o) {
    const w = o.width || 200;
    const h = o.height || 160;
    const pad = 28;
    const xs = points.map((p) => p[0]);
    const ys = points.map((p) => p[1]);
    let x0 = Math.min(...xs);
    let x1 = Math.max(...xs);
    let y0 = Math.min(...ys);
    let y1 = Math.max(...ys);
    if (o.y0 !== undefined) y0 = Math.min(y0, o.y0);
    let sx = (w - 2 * pad) / (x1 - x0 || 1);
    let sy = (h - 2 * pad) / (y1 - y0 || 1);
    if (o.equal) {
      const s = Math.min(sx, sy);
      sx = s;
      sy = s;
    }
    const px = (x) => pad + (x - x0) * sx;
    const py = (y) => h - pad - (y - y0) * sy;
    const svg = svgEl("svg", { width: w, height: h, viewBox: "0 0 " + w + " " + h, class: "plot" });
    svg.append(svgEl("rect", { x: pad, y: pad, width: w - 2 * pad, height: h - 2 * pad, class: "frame" }));
    const line = svgEl("polyline", {
      points: points.map((p) => px(p[0]).toFixed(1) + "," + py(p[1]).toFixed(1)).join(" "),
      class: "curve",
    });
    svg.append(line);
    if (o.markers) {
      const first = points[0];
      const last = points[points.length - 1];
      svg.append(svgEl("circle", { cx: px(first[0]), cy: py(first[1]), r: 3.5, class: "start" }));
      svg.append(svgEl("circle", { cx: px(last[0]), cy: py(last[1]), r: 3.5, class: "goal" }));
    }
    const text = (x, y, s, anchor) => {
      const t = svgEl("text", { x: x, y: y, "text-anchor": anchor || "middle" });
      t.textContent = s;
      svg.append(t);
    };
    text(w / 2, h - 6, o.xlabel);
    text(pad, h - pad + 12, x0.toPrecision(3), "start");
    text(w - pad, h - pad + 12, x1.toPrecision(3), "end");
    text(4, pad - 8, o.ylabel + "  [" + y0.toPrecision(3) + ", " + y1.toPrecision(3) + "]", "start");
    return svg;
  }

  function coordinateTable(title, header, points) {
    const rows = points.map((p, i) => el("tr", {}, [el("td", { text: i }), ...p.map((v) => el("td", { text: v }))]));
    return el("details", {}, [
      el("summary", { text: title + " (" + points.length + " waypoints)" }),
      el("table", { class: "coords" }, [
        el("thead", {}, [el("tr", {}, ["#", ...header].map((c) => el("th", { text: c })))]),
        el("tbody", {}, rows),
      ]),
    ]);
  }

  // ------------------------------------------------------------------ trial detail
  function showTrial(t) {
    const aside = document.getElementById("detail");
    aside.replaceChildren();
    const close = el("button", { type: "button", class: "close", text: "×", "aria-label": "close" });
    close.addEventListener("click", () => {
      aside.hidden = true;
    });
    const facts = [
      ["trial_id", el("code", { id: "detail-trial-id", text: t.trial_id })],
      ["region", t.region],
      ["space", t.space],
      ["status", t.status],
      ["time (s)", fmt(t.time_s, 4)],
      ["first solution (s)", fmt(t.first_solution_time_s, 4)],
      ["cost (cm)", fmt(t.cost_cm, 2)],
      ["min manipulability", fmt(t.min_manipulability, 5)],
      ["collision checks", fmt(t.collision_checks, 0)],
      ["iterations", fmt(t.iterations, 0)],
      ["execution", fmt(t.execution_reason)],
    ];
    if (t.error) facts.push(["error", t.error]);
    const dl = el("dl");
    for (const [k, v] of facts) dl.append(el("dt", { text: k }), el("dd", {}, [v]));
    aside.append(
      close,
      el("h2", { text: t.label }),
      el("p", { class: "sub", text: "query " + t.query_name + " · run " + t.run + " · seed " + t.seed }),
      dl,
    );
    aside.append(
      t.mcap
        ? el("p", {}, [el("a", { id: "detail-mcap", href: t.mcap, text: "MCAP recording of this run" })])
        : el("p", { class: "sub", text: "No MCAP recording next to this trial's results." }),
    );
    aside.append(el("h3", { text: "Tool-tip path (m)" }));
    if (t.ee_path && t.ee_path.length > 1) {
      const views = el("div", { id: "detail-path", class: "views" });
      for (const [i, j, name] of [
        [0, 1, "x–y"],
        [0, 2, "x–z"],
        [1, 2, "y–z"],
      ]) {
        const axes = name.split("–");
        const pts = t.ee_path.map((p) => [p[i], p[j]]);
        views.append(linePlot(pts, { width: 136, height: 136, equal: true, markers: true, xlabel: axes[0], ylabel: axes[1] }));
      }
      const legend = el("p", { class: "sub" }, [
        el("span", { class: "dot start" }),
        " start  ",
        el("span", { class: "dot goal" }),
        " goal; three projections, one scale per view",
      ]);
      aside.append(views, legend, coordinateTable("Coordinates", ["x", "y", "z"], t.ee_path));
    } else {
      aside.append(el("p", { class: "sub", text: "No path (the trial found no solution)." }));
    }
    if (t.joint_path && t.joint_path.length) {
      aside.append(coordinateTable("Joint waypoints (rad)", ["θ1", "θ2", "θ3", "θ4", "θ5", "θ6"], t.joint_path));
    }
    aside.append(
      el("details", {}, [
        el("summary", { text: "Planner parameters" }),
        el("pre", { id: "detail-params", text: JSON.stringify(data.planner_params[t.params], null, 1) }),
      ]),
    );
    aside.append(el("h3", { text: "Manipulability along the path" }));
    if (t.manipulability && t.manipulability.length > 1) {
      const plot = linePlot(t.manipulability, { width: 400, height: 170, xlabel: "normalised path length", ylabel: "manipulability", y0: 0, markers: false });
      plot.id = "detail-manipulability";
      aside.append(plot);
    } else {
      aside.append(el("p", { class: "sub", text: "Not available for this trial." }));
    }
    aside.hidden = false;
    aside.dataset.trial = t.trial_id;
  }

  // ------------------------------------------------------------------ page
  function provenance() {
    const p = data.provenance;
    const box = document.getElementById("provenance");
    box.append(
      el("p", {
        text:
          p.trials + " trials from " + p.files + " results.jsonl files (" + p.lines + " lines, " + p.invalid +
          " invalid skipped, " + p.duplicates + " duplicates dropped). Measured here; columns marked † are " +
          "the paper's reported numbers.",
      }),
      el("p", {}, ["Inputs sha256 ", el("code", { text: p.sha256 })]),
      el("p", {}, ["Command ", el("code", { text: p.command })]),
    );
  }

  // The claims table (the paper's claims, verdict by verdict) is shown only where the leaderboard
  // computed one; there is no placeholder data.
  function claimsSection() {
    if (!data.claims) return null;
    const cols = data.claims.columns.map((c) => ({ key: c, title: c, digits: null }));
    const rows = data.claims.rows.map((r) => Object.fromEntries(cols.map((c, i) => [c.key, r[i]])));
    const t = sortableTable(cols, rows, { cls: "claims" });
    return el("section", { id: "claims" }, [el("h2", { text: "Claims of the paper" }), t.table]);
  }

  function section(s) {
    const out = el("section", { id: s.id }, [el("h2", { text: s.title })]);
    for (const tab of s.tables) {
      const t = sortableTable(s.columns, tab.rows, { cls: "summary", cell: summaryCell });
      t.table.dataset.tier = tab.tier;
      out.append(el("h3", { text: tab.title }), el("div", { class: "scroll" }, [t.table]));
    }
    if (s.plots.length) {
      const figs = s.plots.map((src) =>
        el("figure", {}, [
          el("a", { href: src }, [el("img", { src: src, alt: s.title + " " + src, loading: "lazy" })]),
        ]),
      );
      out.append(el("h3", { text: "Plots" }), el("div", { class: "plots" }, figs));
    }
    const trials = s.trials.map((i) => data.trials[i]);
    const t = sortableTable(data.trial_columns, trials, { cls: "trials", onclick: showTrial });
    const counter = el("span", { class: "sub" });
    trialTables.push({ items: t.items, counter: counter });
    out.append(
      el("h3", {}, ["Trials ", counter]),
      el("p", { class: "sub", text: "Click a row for the trial's path, manipulability and recording." }),
      el("div", { class: "scroll tall" }, [t.table]),
    );
    return out;
  }

  function build() {
    provenance();
    const planners = new Set();
    const queries = new Set();
    for (const t of data.trials) {
      planners.add(t.planner);
      queries.add(t.query_name);
    }
    const controls = document.getElementById("controls");
    controls.append(
      el("span", {}, data.sections.map((s) => el("a", { href: "#" + s.id, text: s.title }))),
      select("filter-planner", "Planner", [...planners].sort(), "planner"),
      select("filter-query", "Query", [...queries].sort(), "query"),
    );
    const main = document.getElementById("content");
    const claims = claimsSection();
    if (claims) main.append(claims);
    for (const s of data.sections) main.append(section(s));
    applyFilters();
    document.body.dataset.ready = "true";
  }

  build();
})();
