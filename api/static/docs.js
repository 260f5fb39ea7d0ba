// The API reference page (/docs): operations of /openapi.json as plain HTML. Same-origin script only.
import { h } from "./dom.js";

function schemaText(schema, spec, depth = 0) {
  if (!schema) return "";
  if (schema.$ref) {
    const name = schema.$ref.split("/").pop();
    return depth > 0 ? name : `${name} ${schemaText(spec.components.schemas[name], spec, depth + 1)}`;
  }
  if (schema.anyOf) return schema.anyOf.map((s) => schemaText(s, spec, depth + 1)).join(" | ");
  if (schema.type === "array") return `[${schemaText(schema.items, spec, depth + 1)}]`;
  if (schema.type === "object" && schema.properties && depth < 2) {
    return "{" + Object.entries(schema.properties).map(([k, v]) => `${k}: ${schemaText(v, spec, depth + 1)}`).join(", ") + "}";
  }
  const bounds = [schema.minimum != null ? `>= ${schema.minimum}` : "", schema.maximum != null ? `<= ${schema.maximum}` : ""].filter(Boolean).join(", ");
  return (schema.enum ? schema.enum.join("|") : schema.type || "any") + (bounds ? ` (${bounds})` : "");
}

async function main() {
  const spec = await (await fetch("/openapi.json")).json();
  const ops = [];
  for (const [path, methods] of Object.entries(spec.paths)) {
    for (const [method, op] of Object.entries(methods)) {
      const params = (op.parameters || []).map((p) => h("li", {}, h("code", {}, `${p.in} ${p.name}`), ": ", schemaText(p.schema, spec), p.description ? ` — ${p.description}` : ""));
      const body = op.requestBody ? schemaText(Object.values(op.requestBody.content)[0].schema, spec) : null;
      const responses = Object.entries(op.responses || {}).map(([code, r]) => h("li", {}, h("code", {}, code), " ", r.description || ""));
      ops.push(
        h(
          "section",
          { class: "op", id: op.operationId || "" },
          h("h2", {}, h("code", {}, `${method.toUpperCase()} ${path}`), " ", h("small", {}, op.operationId || "")),
          op.description ? h("p", {}, op.description) : null,
          params.length ? h("ul", {}, params) : null,
          body ? h("p", {}, "body: ", h("code", {}, body)) : null,
          h("ul", {}, responses),
        ),
      );
    }
  }
  document.getElementById("ops").replaceChildren(...ops);
}

main().catch((e) => {
  document.getElementById("ops").textContent = `could not load /openapi.json: ${e}`;
});
