//! `whatif.html`: one self-contained, offline page (inline CSS and script, the run's case
//! weights and harm vectors embedded as JSON) with sliders for belt use, air bag availability
//! and the LTV share of the fleet, and a choice of the run's re-simulated vehicle variants. The
//! page recomputes harm by group in the browser exactly as the harm stage does: the rate rule of
//! `harm::weights` (P(level | every other case variable) set to the rate, the rest shared in
//! proportion), then the fleet-mix odds rule of `harm::fleet_mix`, then the sums of
//! `harm::aggregate` in case order with Neumaier's compensated summation. A test opens it in
//! headless Chromium, moves the sliders and checks its numbers against the scenario outputs.

use serde::Serialize;

use crate::domain::CASE_KEY_COLUMNS;

/// The case weights the page starts from (`case_weights.parquet`, in its row order).
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Cases {
    pub(crate) case_id: Vec<i64>,
    /// One column per case key (`domain::CASE_KEY_COLUMNS`), values as text.
    pub(crate) keys: Vec<Vec<String>>,
    pub(crate) p: Vec<f64>,
    pub(crate) annual: Vec<f64>,
}

/// A set of harm vectors: the baseline's or a re-simulated scenario's.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Variant {
    pub(crate) name: String,
    pub(crate) label: String,
    /// s0..s6 of each case, flattened (7 per case, in `Cases` order).
    pub(crate) s: Vec<f64>,
    /// P(death | MAIS 0..6) of each case, flattened likewise.
    pub(crate) d: Vec<f64>,
}

/// The field's AIS 3+ share of a group with its design-based 95% interval.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct FieldBand {
    pub(crate) mode: String,
    pub(crate) vehicle: String,
    pub(crate) partner: String,
    pub(crate) share: f64,
    pub(crate) lo: f64,
    pub(crate) hi: f64,
}

/// Everything the page embeds.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct WhatIfData {
    pub(crate) title: String,
    pub(crate) data_label: String,
    pub(crate) synthetic: bool,
    pub(crate) case_keys: Vec<String>,
    pub(crate) cases: Cases,
    pub(crate) variants: Vec<Variant>,
    /// Harm weights of MAIS 0..6 (fatal equivalents).
    pub(crate) harm_weights: Vec<f64>,
    /// The pipeline's own `[harm.weights]`: the sliders' initial settings (null = field).
    pub(crate) belt_rate: Option<f64>,
    pub(crate) airbag_rate: Option<f64>,
    pub(crate) ltv_share: Option<f64>,
    /// `[harm.fleet_mix] baseline_ltv_share` (null: the case-weighted LTV share).
    pub(crate) baseline_ltv_share: Option<f64>,
    pub(crate) field: Vec<FieldBand>,
}

impl WhatIfData {
    pub(crate) fn new_keys() -> Vec<String> {
        CASE_KEY_COLUMNS.iter().map(|k| k.to_string()).collect()
    }
}

/// JSON that can sit inside a `<script>` element.
fn script_json(data: &WhatIfData) -> String {
    serde_json::to_string(data)
        .unwrap_or_else(|_| "null".into())
        .replace("</", "<\\/")
}

/// The page.
pub(crate) fn page(data: &WhatIfData) -> String {
    TEMPLATE
        .replace("__TITLE__", &super::html::escape(&data.title))
        .replace("__DATA__", &script_json(data))
}

const TEMPLATE: &str = r##"<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>What if — __TITLE__</title>
<style>
body{font-family:system-ui,sans-serif;max-width:1150px;margin:1.5em auto;padding:0 1em;color:#222;line-height:1.4}
h1{font-size:1.5em;border-bottom:2px solid #333}
.banner{background:#fde8e8;border:2px solid #c00;color:#700;padding:.5em 1em;font-weight:600}
.controls{display:grid;grid-template-columns:15em 1fr 7em 12em;gap:.5em 1em;align-items:center;background:#f6f6f6;padding:1em;margin:1em 0}
.controls input[type=range]{width:100%}
.val{font-variant-numeric:tabular-nums;font-weight:600}
.field{color:#555;font-size:.9em}
table{border-collapse:collapse;margin:.6em 0 1.4em;font-size:.9em}
th,td{border:1px solid #ccc;padding:.25em .6em}th{background:#f2f2f2}
td.n{text-align:right;font-variant-numeric:tabular-nums}
td.up{color:#a40000}td.down{color:#1a7f37}
.band{position:relative;width:160px;height:14px;background:#f0f0f0;display:inline-block;vertical-align:middle}
.band .iv{position:absolute;top:2px;height:10px;background:#9ecae1}
.band .m{position:absolute;top:0;width:3px;height:14px;background:#c00}
.err{background:#fff7e0;border-left:4px solid #e0a800;padding:.4em .8em}
.note{color:#444;font-size:.9em}
button{margin-right:.5em}
</style>
</head>
<body>
<h1>What if — __TITLE__</h1>
<div id="banner"></div>
<p>Move a slider: the harm stage's arithmetic runs here, on the run's own case weights and harm
vectors (embedded in this page), so every number below is what <code>fsm run</code> would write
for a scenario with that setting. Unticked, a factor stays as in the field.</p>
<div class="controls">
  <label><input type="checkbox" id="belt-on"> belt use</label>
  <input type="range" id="belt" min="0" max="1" step="0.01">
  <span class="val" id="belt-val"></span><span class="field" id="belt-field"></span>
  <label><input type="checkbox" id="airbag-on"> air bag availability</label>
  <input type="range" id="airbag" min="0" max="1" step="0.01">
  <span class="val" id="airbag-val"></span><span class="field" id="airbag-field"></span>
  <label><input type="checkbox" id="ltv-on"> LTV share of the fleet</label>
  <input type="range" id="ltv" min="0" max="1" step="0.01">
  <span class="val" id="ltv-val"></span><span class="field" id="ltv-field"></span>
  <label for="variant">vehicles</label>
  <select id="variant"></select>
  <span></span><span></span>
</div>
<p><button id="reset">reset to the run</button><span class="note" id="status"></span></p>
<div id="error"></div>
<h2>Harm by group, a year</h2>
<table id="groups"></table>
<p class="note">Band: the field's AIS 3+ share of the group with its design-based 95% interval
(blue) and the model's share (red mark). The field interval is the sampling uncertainty of the
NASS CDS estimate; the model has no replicate weights yet, so its own interval is not drawn.</p>
<h2>Every group and MAIS level</h2>
<details><summary>expected occupants and deaths a year by group and level</summary>
<table id="levels"></table></details>
<script type="application/json" id="data">__DATA__</script>
<script>
"use strict";
const D = JSON.parse(document.getElementById("data").textContent);
const N = D.cases.p.length;
const KEY = {};
D.case_keys.forEach((k, j) => { KEY[k] = D.cases.keys[j]; });
const ALL = "all";

// Neumaier's compensated sum in the order given (table::stable_sum).
function stableSum(values) {
  let sum = 0, comp = 0;
  for (const v of values) {
    const t = sum + v;
    comp += Math.abs(sum) >= Math.abs(v) ? (sum - t) + v : (v - t) + sum;
    sum = t;
  }
  return sum + comp;
}

// Per-row sums over groups of rows with equal keys, each summed in row order (table::GroupSums).
function groupSums(keyOf, columns) {
  const members = new Map();
  for (let i = 0; i < N; i++) {
    const k = keyOf(i);
    let m = members.get(k);
    if (!m) { m = []; members.set(k, m); }
    m.push(i);
  }
  const out = columns.map(() => new Float64Array(N));
  for (const m of members.values()) {
    columns.forEach((col, c) => {
      const s = stableSum(m.map(i => col[i]));
      for (const i of m) out[c][i] = s;
    });
  }
  return out;
}

// harm::weights::set_level_rate: P(column = level | every other case variable) = rate.
function setLevelRate(w, column, level, rate) {
  const others = D.case_keys.filter(k => k !== column);
  const total = stableSum(w.annual);
  const target = KEY[column].map(v => v === level);
  const pOther = w.p.map((p, i) => target[i] ? 0 : p);
  const isT = target.map(t => t ? 1 : 0), isO = target.map(t => t ? 0 : 1);
  const [mass, otherMass, nT, nO] = groupSums(i => others.map(k => KEY[k][i]).join("\u0001"),
    [w.p, pOther, isT, isO]);
  const p = new Array(N), annual = new Array(N);
  for (let i = 0; i < N; i++) {
    if (nT[i] === 0 && rate > 0) throw new Error(`case ${D.cases.case_id[i]}: the grid has no ${column} = ${level} case beside it`);
    if (nO[i] === 0 && rate < 1) throw new Error(`case ${D.cases.case_id[i]}: the grid has only ${column} = ${level} here`);
    if (target[i]) p[i] = mass[i] * rate;
    else if (otherMass[i] > 0) p[i] = mass[i] * (1 - rate) * w.p[i] / otherMass[i];
    else p[i] = mass[i] * (1 - rate) / nO[i];
    annual[i] = p[i] * total;
  }
  return { p, annual };
}

// harm::fleet_mix::baseline_ltv_share: the case-weighted LTV share of subject vehicles.
function baselineLtvShare(w) {
  return stableSum(w.p.filter((_, i) => KEY.vehicle[i] === "ltv"));
}

// harm::fleet_mix::reweight_fleet_mix: the odds rule, normalised within each mode.
function reweightFleetMix(w, s, s0) {
  if (!(s0 > 0 && s0 < 1)) throw new Error(`the baseline LTV share is ${s0}; the rule needs it strictly between 0 and 1`);
  const total = stableSum(w.annual);
  const share = (v, x) => v === "ltv" ? x : 1 - x;
  const f = new Array(N), pf = new Array(N);
  for (let i = 0; i < N; i++) {
    const subject = share(KEY.vehicle[i], s) / share(KEY.vehicle[i], s0);
    f[i] = KEY.mode[i] === "headon" ? subject * (share(KEY.partner[i], s) / share(KEY.partner[i], s0)) : subject;
    pf[i] = w.p[i] * f[i];
  }
  const [mass, weighted] = groupSums(i => KEY.mode[i], [w.p, pf]);
  const p = new Array(N), annual = new Array(N);
  for (let i = 0; i < N; i++) {
    if (mass[i] > 0 && weighted[i] <= 0) throw new Error(`mode ${KEY.mode[i]}: at an LTV share of ${s} no vehicle pairing keeps any weight`);
    p[i] = weighted[i] > 0 ? w.p[i] * f[i] * mass[i] / weighted[i] : 0;
    annual[i] = p[i] * total;
  }
  return { p, annual };
}

const GROUPINGS = [[], ["mode"], ["vehicle"], ["mode", "vehicle"], ["mode", "vehicle", "partner"]];
const BY_ID = Array.from({ length: N }, (_, i) => i).sort((a, b) => D.cases.case_id[a] - D.cases.case_id[b]);

// harm::aggregate::harm_table: Σ annual·s_k and Σ annual·s_k·d_k per group, in case order.
function harmTable(w, v) {
  const rows = [];
  for (const keys of GROUPINGS) {
    const headonOnly = keys.length === 3;
    const groups = new Map();
    for (const i of BY_ID) {
      if (headonOnly && KEY.mode[i] !== "headon") continue;
      const label = ["mode", "vehicle", "partner"].map(c => keys.includes(c) ? KEY[c][i] : ALL);
      const k = label.join("|");
      let g = groups.get(k);
      if (!g) { g = { label, idx: [] }; groups.set(k, g); }
      g.idx.push(i);
    }
    const sorted = [...groups.values()].sort((a, b) => a.label.join("\u0001") < b.label.join("\u0001") ? -1 : 1);
    for (const g of sorted) {
      const group = stableSum(g.idx.map(i => w.annual[i]));
      for (let k = 0; k < 7; k++) {
        const occ = stableSum(g.idx.map(i => w.annual[i] * v.s[7 * i + k]));
        const deaths = stableSum(g.idx.map(i => w.annual[i] * v.s[7 * i + k] * v.d[7 * i + k]));
        rows.push({ mode: g.label[0], vehicle: g.label[1], partner: g.label[2], mais: k,
          occupants: occ, share: group > 0 ? occ / group : null, group, deaths,
          fe: occ * D.harm_weights[k] });
      }
    }
  }
  return rows;
}

function compute(settings) {
  let w = { p: D.cases.p.slice(), annual: D.cases.annual.slice() };
  if (settings.belt !== null) w = setLevelRate(w, "belt", "belted", settings.belt);
  if (settings.airbag !== null) w = setLevelRate(w, "airbag", "available", settings.airbag);
  if (settings.ltv !== null) {
    const s0 = D.baseline_ltv_share !== null ? D.baseline_ltv_share : baselineLtvShare(w);
    w = reweightFleetMix(w, settings.ltv, s0);
  }
  const v = D.variants.find(x => x.name === settings.variant) || D.variants[0];
  return harmTable(w, v);
}

function groupName(m, v, w) {
  const parts = [];
  if (m === "single") parts.push("single-vehicle");
  if (m === "headon") parts.push("head-on");
  if (v !== ALL) parts.push((v === "ltv" ? "LTV" : "car") + " occupants");
  if (w !== ALL) parts.push("with " + (w === "ltv" ? "LTV" : "car") + " partner");
  return parts.length ? parts.join(", ") : "all occupants";
}
const fmt = x => x === null || !isFinite(x) ? "—" : Math.round(x).toLocaleString("en-US");
const pct = x => x === null || !isFinite(x) ? "—" : (100 * x).toFixed(2) + "%";
const signed = x => (x > 0.5 ? "+" : "") + fmt(x);
const full = x => x === null ? "" : String(x);

function fieldShare(column, level) {
  const mass = stableSum(D.cases.p.filter((_, i) => KEY[column][i] === level));
  return mass / stableSum(D.cases.p);
}

const ctl = {};
for (const id of ["belt", "airbag", "ltv"]) {
  ctl[id] = { range: document.getElementById(id), on: document.getElementById(id + "-on"),
    val: document.getElementById(id + "-val"), field: document.getElementById(id + "-field") };
}
const FIELD = { belt: fieldShare("belt", "belted"), airbag: fieldShare("airbag", "available"),
  ltv: D.baseline_ltv_share !== null ? D.baseline_ltv_share : baselineLtvShare({ p: D.cases.p }) };
const INITIAL = { belt: D.belt_rate, airbag: D.airbag_rate, ltv: D.ltv_share };
const select = document.getElementById("variant");
for (const v of D.variants) {
  const o = document.createElement("option");
  o.value = v.name; o.textContent = v.label; select.appendChild(o);
}
let BASE = null;

function settings() {
  const get = id => ctl[id].on.checked ? parseFloat(ctl[id].range.value) : null;
  return { belt: get("belt"), airbag: get("airbag"), ltv: get("ltv"), variant: select.value };
}

function reset() {
  for (const id of ["belt", "airbag", "ltv"]) {
    const x = INITIAL[id];
    ctl[id].on.checked = x !== null;
    ctl[id].range.value = String(x !== null ? x : FIELD[id]);
    ctl[id].field.textContent = (id === "ltv" ? "baseline " : "field ") + pct(FIELD[id]);
  }
  select.value = D.variants[0].name;
  update();
}

function band(m, v, w, model) {
  const f = D.field.find(x => x.mode === m && x.vehicle === v && x.partner === w);
  if (!f) return "";
  const top = Math.max(f.hi, model || 0) * 1.15 || 1;
  const x = u => (100 * u / top).toFixed(1) + "%";
  const inside = model !== null && model >= f.lo && model <= f.hi;
  return `<span class="band" title="field ${pct(f.share)} (${pct(f.lo)} – ${pct(f.hi)})">` +
    `<span class="iv" style="left:${x(f.lo)};width:${x(f.hi - f.lo)}"></span>` +
    (model === null ? "" : `<span class="m" style="left:${x(model)}"></span>`) + `</span> ` +
    `${pct(f.lo)} – ${pct(f.hi)} ${model === null ? "" : inside ? "✓ inside" : "✗ outside"}`;
}

function render(rows) {
  const groups = [];
  for (const r of rows) {
    if (!groups.some(g => g.mode === r.mode && g.vehicle === r.vehicle && g.partner === r.partner)) groups.push(r);
  }
  const of = (t, g) => t.filter(r => r.mode === g.mode && r.vehicle === g.vehicle && r.partner === g.partner);
  const sum = (t, g, f, lo) => of(t, g).filter(r => r.mais >= lo).reduce((a, r) => a + f(r), 0);
  let h = "<tr><th>group</th><th>occupants</th><th>MAIS 3+</th><th>change</th><th>MAIS 3+ share</th>" +
    "<th>field MAIS 3+ share, 95% interval</th><th>deaths</th><th>change</th><th>harm (fatal equivalents)</th><th>change</th></tr>";
  for (const g of groups) {
    const a = sum(rows, g, r => r.occupants, 3), a0 = sum(BASE, g, r => r.occupants, 3);
    const d = sum(rows, g, r => r.deaths, 0), d0 = sum(BASE, g, r => r.deaths, 0);
    const fe = sum(rows, g, r => r.fe, 0), fe0 = sum(BASE, g, r => r.fe, 0);
    const share = g.group > 0 ? a / g.group : null;
    const cls = x => x > 0.5 ? "n up" : x < -0.5 ? "n down" : "n";
    h += `<tr data-mode="${g.mode}" data-vehicle="${g.vehicle}" data-partner="${g.partner}">` +
      `<td>${groupName(g.mode, g.vehicle, g.partner)}</td><td class="n">${fmt(g.group)}</td>` +
      `<td class="n" data-kind="mais3plus" data-value="${full(a)}">${fmt(a)}</td><td class="${cls(a - a0)}">${signed(a - a0)}</td>` +
      `<td class="n">${pct(share)}</td><td>${band(g.mode, g.vehicle, g.partner, share)}</td>` +
      `<td class="n" data-kind="deaths_total" data-value="${full(d)}">${fmt(d)}</td><td class="${cls(d - d0)}">${signed(d - d0)}</td>` +
      `<td class="n" data-kind="fe_total" data-value="${full(fe)}">${fmt(fe)}</td><td class="${cls(fe - fe0)}">${signed(fe - fe0)}</td></tr>`;
  }
  document.getElementById("groups").innerHTML = h;
  let l = "<tr><th>group</th><th>MAIS</th><th>expected occupants</th><th>expected deaths</th><th>fatal equivalents</th></tr>";
  for (const r of rows) {
    l += `<tr><td>${groupName(r.mode, r.vehicle, r.partner)}</td><td class="n">${r.mais}</td>` +
      `<td class="n" data-kind="occupants" data-mode="${r.mode}" data-vehicle="${r.vehicle}" data-partner="${r.partner}" data-mais="${r.mais}" data-value="${full(r.occupants)}">${fmt(r.occupants)}</td>` +
      `<td class="n" data-kind="deaths" data-mode="${r.mode}" data-vehicle="${r.vehicle}" data-partner="${r.partner}" data-mais="${r.mais}" data-value="${full(r.deaths)}">${fmt(r.deaths)}</td>` +
      `<td class="n" data-kind="fe" data-mode="${r.mode}" data-vehicle="${r.vehicle}" data-partner="${r.partner}" data-mais="${r.mais}" data-value="${full(r.fe)}">${fmt(r.fe)}</td></tr>`;
  }
  document.getElementById("levels").innerHTML = l;
}

function update() {
  const s = settings();
  for (const id of ["belt", "airbag", "ltv"]) {
    ctl[id].val.textContent = s[id] === null ? "field" : pct(s[id]);
  }
  const err = document.getElementById("error");
  try {
    const rows = compute(s);
    err.innerHTML = "";
    render(rows);
    document.getElementById("status").textContent = " recomputed " + rows.length + " group × level rows from " + N + " cases";
    document.body.dataset.state = JSON.stringify(s);
  } catch (e) {
    err.innerHTML = `<p class="err">${String(e.message)}</p>`;
  }
}

if (D.synthetic) {
  document.getElementById("banner").innerHTML = '<p class="banner">SYNTHETIC DATA: the synthetic sample of <code>fsm synth</code>, not NASS CDS.</p>';
}
for (const id of ["belt", "airbag", "ltv"]) {
  ctl[id].range.addEventListener("input", () => { ctl[id].on.checked = true; update(); });
  ctl[id].on.addEventListener("change", update);
}
select.addEventListener("change", update);
document.getElementById("reset").addEventListener("click", reset);
BASE = compute({ belt: INITIAL.belt, airbag: INITIAL.airbag, ltv: INITIAL.ltv, variant: D.variants[0].name });
reset();
window.fsmWhatIfReady = true;
</script>
</body>
</html>
"##;
