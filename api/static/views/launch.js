// Launch form: POST /api/runs with a RunConfig. The fields are RunConfig's own, read from the
// OpenAPI schema (GET /openapi.json): names, types, bounds, defaults and help come from the model,
// so a setting added there appears here with nothing spelled twice. The learner's hyperparameters
// (RunConfig.ppo) sit in a folded group; only those changed from their defaults are sent.

import { algorithms, api, describeError, getToken } from "../api.js";
import { h } from "../dom.js";

// Fields with a kind of their own: options from /api/tasks and /api/algorithms, a comma list.
const SPECIAL = { task: "task", algorithm: "registry", variant: "registry", audit: "list?" };

/** The form's fields [key, kind, default, help, bounds] from a pydantic model's JSON schema. */
export function schemaFields(schemas, model, prefix = "") {
  const out = [];
  for (const [name, raw] of Object.entries(schemas[model].properties)) {
    const key = prefix + name;
    const alts = raw.anyOf || [raw];
    const p = alts.find((a) => a.type !== "null") || raw;
    const optional = alts.some((a) => a.type === "null");
    const help = String(raw.description || "").split("; a stored config without")[0];
    if (p.$ref || raw.$ref) {
      const sub = (p.$ref || raw.$ref).split("/").pop();
      out.push([key, "group", null, help || schemas[sub].description || "", { fields: schemaFields(schemas, sub, key + ".") }]);
      continue;
    }
    let kind = prefix ? null : SPECIAL[name];
    if (!kind) {
      if (p.enum) kind = "select:" + p.enum.join(",");
      else if (p.type === "boolean") kind = "select:true,false";
      else if (p.type === "integer") kind = optional ? "int?" : "int";
      else if (p.type === "number") kind = optional ? "num?" : "num";
      else if (p.type === "array") kind = "list";
      else kind = optional ? "str?" : "str";
    }
    const d = raw.default;
    const dflt = d == null ? (name === "task" ? "Walker-v0" : "") : Array.isArray(d) ? d.join(",") : String(d);
    out.push([key, kind, dflt, help, { min: p.minimum ?? p.exclusiveMinimum, max: p.maximum, optional }]);
  }
  return out;
}

/** Minutes for people, never "0.0 h": "0.4 min", "12 min", "2 h 05 min" (as aiea_service.study.estimate.minutes). */
export function minutesText(m) {
  if (m < 0.05) return "<0.1 min";
  if (m < 10) return `${m.toFixed(1)} min`;
  if (m < 90) return `${Math.round(m)} min`;
  return `${Math.floor(m / 60)} h ${String(Math.round(m % 60)).padStart(2, "0")} min`;
}

function cliFlag(key) {
  return "--" + key.replace(/[._]/g, "-"); // ppo.learning_rate -> --ppo-learning-rate, as aiea run spells it
}
const domId = (key) => `launch-${key.replace(/\./g, "-")}`;

export function launchView(root) {
  let disposed = false;
  const formError = h("div", { id: "launch-error", class: "error-box", hidden: true, role: "alert" });
  const tokenHint = h("p", { id: "launch-token-hint", class: "muted small" });
  const submit = h("button", { type: "submit", id: "launch-submit", class: "primary" }, "Launch run");
  const preview = h("pre", { id: "launch-preview", class: "small" });
  const taskInfo = h("span", { id: "launch-task-info", class: "muted small" });
  const inputs = {};
  const errs = {};
  const defaults = {};
  let FIELDS = []; // the leaf fields, nested ones included (their keys "ppo.x")
  function fieldRow([key, kind, dflt, help, bounds]) {
    if (kind === "group") {
      return h("details", { class: "field-group", id: domId(key), "data-field": key },
        h("summary", {}, h("code", {}, key), " ", h("span", { class: "muted small" }, help)),
        bounds.fields.map(fieldRow));
    }
    FIELDS.push([key, kind]);
    defaults[key] = dflt;
    const id = domId(key);
    let input;
    if (kind === "task" || kind === "registry") {
      input = h("select", { id, name: key, required: true }, h("option", { value: dflt }, dflt));
    } else if (kind.startsWith("select:")) {
      input = h("select", { id, name: key }, kind.slice(7).split(",").map((v) => h("option", { value: v, selected: v === dflt }, v)));
    } else {
      const numeric = kind.startsWith("int") || kind.startsWith("num");
      input = h("input", {
        id,
        name: key,
        type: numeric ? "number" : "text",
        step: kind.startsWith("int") ? 1 : numeric ? "any" : null,
        min: numeric && bounds.min != null ? bounds.min : null,
        max: numeric && bounds.max != null ? bounds.max : null,
        value: dflt,
        placeholder: kind.endsWith("?") ? (key === "max_evals" ? "task budget" : key === "ppo_updates" ? "episode length" : "") : null,
        spellcheck: "false",
      });
    }
    inputs[key] = input;
    errs[key] = h("small", { class: "field-error", "data-error-for": key, id: `${id}-error`, role: "alert" });
    return h(
      "div",
      { class: "field", "data-field": key },
      h("label", { for: id }, h("code", {}, key.split(".").pop())), // inside its group: the leaf's name
      input,
      key === "task" ? taskInfo : null,
      h("small", { class: "help muted" }, h("span", { id: `${id}-help` }, help), " · ", h("code", {}, cliFlag(key))),
      errs[key],
    );
  }
  const fieldsBox = h("div", { id: "launch-fields" }, h("p", { class: "muted small" }, "loading the run settings…"));
  // Presets (GET /api/presets): quick is applied on load, paper is one click away; editing a preset's field makes it custom.
  const presetBar = h("div", { id: "launch-presets", class: "presets", role: "group", "aria-label": "presets" }, h("span", { class: "muted small" }, "loading presets…"));
  const presetHelp = h("p", { id: "launch-preset-help", class: "muted small" });
  const estimateEl = h("p", { id: "launch-estimate", class: "estimate", "aria-live": "polite" }, "estimating…");
  const form = h("form", { id: "launch-form", "data-testid": "launch-form", novalidate: true },
    h("div", { class: "field preset-field" }, h("label", {}, "preset"), presetBar, presetHelp),
    fieldsBox, estimateEl, h("div", { class: "form-actions" }, submit, tokenHint), formError);
  root.append(
    h("div", { class: "view-head" }, h("a", { href: "#/", class: "back" }, "‹ runs"), h("h1", {}, "Launch a run")),
    h("div", { class: "launch-grid" }, h("section", { class: "panel" }, form), h("section", { class: "panel" }, h("h3", {}, "Request"), preview)),
  );

  let tasks = [];
  const showTaskInfo = () => {
    const t = tasks.find((x) => x.id === inputs.task.value);
    taskInfo.textContent = t ? `${t.difficulty} · ${t.max_steps} steps · default budget ${t.budget}` : "";
  };

  function value(kind, raw) {
    if (kind.startsWith("int")) return /^-?\d+$/.test(raw) ? Number(raw) : raw;
    if (kind.startsWith("num")) return raw !== "" && Number.isFinite(Number(raw)) ? Number(raw) : raw;
    if (kind === "select:true,false") return raw === "true";
    if (kind.startsWith("list"))
      return raw
        .split(/[\s,]+/)
        .filter(Boolean)
        .map((v) => (/^-?\d+$/.test(v) ? Number(v) : v));
    return raw;
  }
  function body() {
    const out = {};
    for (const [key, kind] of FIELDS) {
      const raw = String(inputs[key].value ?? "").trim();
      const dot = key.indexOf(".");
      if (dot > 0) {
        if (raw === defaults[key]) continue; // a nested setting goes only when changed
        const part = key.slice(0, dot);
        out[part] = out[part] || {};
        out[part][key.slice(dot + 1)] = raw === "" && kind.endsWith("?") ? null : value(kind, raw);
        continue;
      }
      if (kind.endsWith("?") && raw === "") continue;
      out[key] = value(kind, raw);
    }
    return out;
  }

  function renderPreview() {
    const b = body();
    const flags = (obj, prefix) =>
      Object.entries(obj).flatMap(([k, v]) =>
        v && typeof v === "object" && !Array.isArray(v) ? flags(v, prefix + k + ".") : [`${cliFlag(prefix + k)} ${Array.isArray(v) ? v.join(",") : v}`]);
    const cli = ["aiea run", ...flags(b, "")].join(" ");
    preview.textContent = `POST /api/runs\n${JSON.stringify(b, null, 2)}\n\n# the same run from the command line:\n${cli}`;
    const t = getToken();
    tokenHint.textContent = t ? "sent with the saved API token" : "no API token saved: paste the token in the header first (the server answers 401 without it)";
    tokenHint.className = t ? "muted small" : "error-text small";
  }

  function clearErrors() {
    formError.hidden = true;
    formError.replaceChildren();
    for (const e of Object.values(errs)) e.textContent = "";
    for (const i of Object.values(inputs)) i.removeAttribute("aria-invalid");
  }

  let presets = [];
  let presetName = "";
  const PRESET_KEYS = ["pop_size", "max_evals", "ppo_updates", "audit"];
  function showPresetButtons() {
    presetBar.replaceChildren(
      ...presets.map((p) =>
        h("button", { type: "button", class: "preset" + (p.name === presetName ? " active" : ""), id: `launch-preset-${p.name}`,
          "aria-pressed": String(p.name === presetName), title: p.description, onclick: () => applyPreset(p.name) },
          p.name, p.estimate ? h("small", { class: "muted" }, ` ~${minutesText(p.estimate.cpu_minutes)} CPU`) : null),
      ),
      h("span", { class: "muted small", id: "launch-preset-state" }, presetName ? "" : "custom settings"),
    );
    const p = presets.find((x) => x.name === presetName);
    presetHelp.textContent = p ? p.description : "your own settings (pick a preset to start again)";
  }
  function applyPreset(name) {
    const p = presets.find((x) => x.name === name);
    if (!p) return;
    for (const k of PRESET_KEYS) {
      const v = p.fields[k];
      inputs[k].value = v == null ? "" : Array.isArray(v) ? v.join(",") : String(v);
    }
    presetName = name;
    showPresetButtons();
    renderPreview();
    scheduleEstimate();
  }
  let estimateTimer = null;
  let estimateSeq = 0;
  function scheduleEstimate() {
    clearTimeout(estimateTimer);
    estimateTimer = setTimeout(runEstimate, 250);
  }
  async function runEstimate() {
    const seq = ++estimateSeq;
    try {
      const e = await api("/api/estimate", { method: "POST", body: body() });
      if (disposed || seq !== estimateSeq) return;
      estimateEl.className = "estimate";
      estimateEl.replaceChildren(h("b", {}, "Estimated: "), `~${minutesText(e.cpu_minutes)} CPU, ~${minutesText(e.wall_minutes)} wall on this server`,
        h("br"), h("small", { class: "muted" }, `${e.text.split(": ").slice(1).join(": ")}; ${e.cost_source}`));
      estimateEl.dataset.cpuMinutes = String(e.cpu_minutes);
    } catch (err) {
      if (disposed || seq !== estimateSeq) return;
      estimateEl.className = "estimate muted";
      estimateEl.textContent = "no estimate: " + describeError(err);
      delete estimateEl.dataset.cpuMinutes;
    }
  }
  form.addEventListener("input", (ev) => {
    if (PRESET_KEYS.some((k) => ev.target === inputs[k]) && presetName) {
      presetName = "";
      showPresetButtons();
    }
    renderPreview();
    scheduleEstimate();
  });
  let registry = [];
  const showVariants = () => {
    // the chosen algorithm's own variants (the registry's order: its default first)
    const a = registry.find((x) => x.name === inputs.algorithm.value);
    if (!a) return;
    const cur = inputs.variant.value;
    inputs.variant.replaceChildren(...a.variants.map((v) => h("option", { value: v }, v)));
    inputs.variant.value = a.variants.includes(cur) ? cur : a.variants[0];
  };
  form.addEventListener("change", (ev) => {
    if (ev.target === inputs.algorithm) showVariants();
    if (ev.target === inputs.task) loadPresets(false);
    showTaskInfo();
    renderPreview();
    scheduleEstimate();
  });
  function loadPresets(first) {
    return api(`/api/presets?task=${encodeURIComponent(inputs.task.value || "Walker-v0")}`)
      .then((list) => {
        if (disposed) return;
        presets = list || [];
        if (first) applyPreset("quick");
        else showPresetButtons();
      })
      .catch((err) => {
        presetBar.replaceChildren(h("span", { class: "error-text small" }, "no presets: " + describeError(err)));
      });
  }
  window.addEventListener("aiea-token", renderPreview);
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    clearErrors();
    submit.disabled = true;
    submit.textContent = "Launching…";
    try {
      const run = await api("/api/runs", { method: "POST", body: body() });
      if (disposed) return;
      window.dispatchEvent(new CustomEvent("aiea-runs-changed"));
      window.location.hash = `#/runs/${encodeURIComponent(run.run_id)}`;
    } catch (err) {
      if (disposed) return;
      const general = [];
      if (err.status === 422 && Array.isArray(err.detail)) {
        for (const d of err.detail) {
          const loc = Array.isArray(d.loc) ? d.loc : [];
          const path = loc.filter((p) => typeof p === "string" && p !== "body");
          const field = [path.join("."), path[0]].find((k) => k && inputs[k]);
          const msg = String(d.msg || JSON.stringify(d)).replace(/^Value error, /, "");
          if (field) {
            errs[field].textContent = (errs[field].textContent ? errs[field].textContent + "; " : "") + msg;
            inputs[field].setAttribute("aria-invalid", "true");
          } else general.push((loc.filter((p) => p !== "body").join(".") || "request") + ": " + msg);
        }
        formError.hidden = false;
        formError.replaceChildren(h("b", {}, "The server refused this configuration (422)."), general.length ? h("ul", {}, general.map((g) => h("li", {}, g))) : " See the fields marked in red.");
      } else {
        formError.hidden = false;
        formError.textContent = describeError(err);
      }
    } finally {
      submit.disabled = false;
      submit.textContent = "Launch run";
    }
  });

  const schemaLoad = api("/openapi.json")
    .then((spec) => {
      if (disposed) return;
      FIELDS = [];
      fieldsBox.replaceChildren(...schemaFields(spec.components.schemas, "RunConfig").map(fieldRow));
      renderPreview();
    })
    .catch((err) => {
      formError.hidden = false;
      formError.textContent = "Could not load the run settings (GET /openapi.json): " + describeError(err);
      throw err;
    });
  const taskList = schemaLoad
    .then(() => api("/api/tasks"))
    .then((list) => {
      if (disposed) return;
      tasks = list || [];
      const cur = inputs.task.value;
      inputs.task.replaceChildren(...tasks.map((t) => h("option", { value: t.id }, `${t.id}`)));
      inputs.task.value = tasks.some((t) => t.id === cur) ? cur : tasks.length ? tasks[0].id : "";
      inputs.task.dataset.loaded = "true";
      showTaskInfo();
      renderPreview();
    })
    .catch((err) => {
      if (formError.hidden) {
        formError.hidden = false;
        formError.textContent = "Could not load the task list: " + describeError(err);
      }
      throw err;
    });
  const algorithmList = schemaLoad
    .then(() => algorithms())
    .then((list) => {
      if (disposed) return;
      const cur = inputs.algorithm.value;
      inputs.algorithm.replaceChildren(...list.map((a) => h("option", { value: a.name, title: a.summary }, a.name)));
      inputs.algorithm.value = list.some((a) => a.name === cur) ? cur : list.length ? list[0].name : "";
      registry = list;
      showVariants();
      const names = list.map((a) => a.name);
      document.getElementById("launch-algorithm-help").textContent =
        names.length > 1 ? `${names.slice(0, -1).join(", ")} or ${names[names.length - 1]}` : names.join("");
      renderPreview();
    })
    .catch((err) => {
      if (formError.hidden) {
        formError.hidden = false;
        formError.textContent = "Could not load the algorithm list: " + describeError(err);
      }
      throw err;
    });
  Promise.all([taskList, algorithmList])
    .then(() => loadPresets(true))
    .then(() => {
      if (!disposed) form.dataset.ready = "true";
    })
    .catch(() => {});
  renderPreview();
  return () => {
    disposed = true;
    window.removeEventListener("aiea-token", renderPreview);
  };
}
