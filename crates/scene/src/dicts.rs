//! The libFuzzer dictionaries and schema seeds of the fuzz targets (`fuzz/dicts/`, docs/reliability.md,
//! "Fuzzing"), generated from the scene format's JSON Schema so that a key or enum value added
//! to the format reaches the fuzzers. libFuzzer splices these tokens into its mutations, so
//! inputs keep the structure the parser expects and reach validation sooner.
//!
//! - `scene.dict`: every key (as `"key":`), every string enum value (as `"value"`), JSON
//!   tokens, and the dotted `--set` paths (as `path=`);
//! - `overrides.dict`: the dotted paths (as `path=`), the enum values and value tokens;
//! - `mesh.dict`: OBJ and ASCII STL keywords.
//!
//! A second walk of the schema gives the `overrides` target's schema seeds
//! (`fuzz/seeds/overrides-schema/`, [`fuzz_override_seeds`]): one input per `--set` path and
//! kind of value (each enum value, each bound and the double across it, ...).
//!
//! `crates/scene/tests/docs.rs` compares the files with this output;
//! `KATOPTRA_BLESS=1 cargo test -p katoptra-scene` rewrites them.

use crate::schema::schema_value;
use serde_json::{Map, Value};
use std::collections::{BTreeSet, HashSet};
use std::sync::OnceLock;

/// How deep a path may grow through `$ref`s (the format nests 4 levels; recursive
/// definitions would otherwise never end).
const MAX_REF_DEPTH: usize = 6;

/// Numbers and literals that sit at the edges of what the parsers accept.
const VALUE_TOKENS: [&str; 10] = [
    "0", "-1", "1e308", "1e-9", "0.5", "nan", "inf", "true", "false", "null",
];

const MESH_KEYWORDS: [&str; 23] = [
    "v ",
    "vn ",
    "vt ",
    "f ",
    "o ",
    "g ",
    "s ",
    "#",
    "/",
    "//",
    "\n",
    "solid ",
    "facet normal ",
    "outer loop",
    "vertex ",
    "endloop",
    "endfacet",
    "endsolid",
    " -1",
    " 0",
    " 1e308",
    " nan",
    " inf",
];

/// The definition a node's `$ref` names (`#/$defs/MirrorSpec` -> `MirrorSpec`).
fn ref_target(node: &Map<String, Value>) -> Option<&str> {
    node.get("$ref")?.as_str()?.rsplit('/').next()
}

#[derive(Default)]
struct Words<'a> {
    keys: BTreeSet<String>,
    enums: BTreeSet<String>,
    /// Dotted paths from the root, through `$ref`s and array items.
    paths: BTreeSet<String>,
    /// (definition, path) pairs already expanded.
    seen: HashSet<(&'a str, Vec<&'a str>)>,
}

impl<'a> Words<'a> {
    fn walk(&mut self, defs: &'a Map<String, Value>, node: &'a Value, path: &[&'a str]) {
        let Value::Object(node) = node else { return };
        if let Some(name) = ref_target(node)
            && path.len() < MAX_REF_DEPTH
            && self.seen.insert((name, path.to_vec()))
            && let Some(def) = defs.get(name)
        {
            self.walk(defs, def, path);
        }
        if let Some(Value::Array(values)) = node.get("enum") {
            self.enums
                .extend(values.iter().filter_map(Value::as_str).map(str::to_string));
        }
        if let Some(Value::String(value)) = node.get("const") {
            self.enums.insert(value.clone());
        }
        if let Some(Value::Object(props)) = node.get("properties") {
            for (key, sub) in props {
                let mut p = path.to_vec();
                p.push(key);
                self.keys.insert(key.clone());
                self.paths.insert(p.join("."));
                self.walk(defs, sub, &p);
            }
        }
        for tag in ["items", "additionalProperties"] {
            if let Some(sub) = node.get(tag) {
                self.walk(defs, sub, path);
            }
        }
        for tag in ["oneOf", "anyOf", "allOf"] {
            if let Some(Value::Array(subs)) = node.get(tag) {
                subs.iter().for_each(|sub| self.walk(defs, sub, path));
            }
        }
    }
}

/// One dictionary line, `name="token"`. libFuzzer's dictionary syntax knows only the escapes
/// `\\`, `\"` and `\xHH` (libFuzzer's `ParseDictionaryFile`), so everything outside
/// printable ASCII is written as `\xHH`.
fn entry(out: &mut String, name: &str, index: usize, token: &str) {
    out.push_str(&format!("{name}_{index}=\""));
    for c in token.chars() {
        match c {
            '\\' | '"' => {
                out.push('\\');
                out.push(c);
            }
            ' '..='~' => out.push(c),
            _ => out.push_str(&format!("\\x{:02X}", u32::from(c))),
        }
    }
    out.push_str("\"\n");
}

fn section<'t>(out: &mut String, name: &str, tokens: impl IntoIterator<Item = &'t str>) {
    for (i, t) in tokens.into_iter().enumerate() {
        entry(out, name, i, t);
    }
}

/// The scene format's JSON Schema and its definitions (`$defs`, or draft 7's `definitions`),
/// which its `$ref`s name.
fn schema_and_defs() -> (&'static Value, &'static Map<String, Value>) {
    static EMPTY: OnceLock<Map<String, Value>> = OnceLock::new();
    let root = schema_value();
    let defs = ["$defs", "definitions"]
        .iter()
        .find_map(|k| root.get(*k).and_then(Value::as_object))
        .unwrap_or_else(|| EMPTY.get_or_init(Map::new));
    (root, defs)
}

/// The three dictionaries as (file name in `fuzz/dicts/`, contents).
pub fn fuzz_dictionaries() -> Vec<(&'static str, String)> {
    let (root, defs) = schema_and_defs();
    let mut words = Words::default();
    words.walk(defs, root, &[]);
    let quoted_keys: Vec<String> = words.keys.iter().map(|k| format!("\"{k}\":")).collect();
    let quoted_enums: Vec<String> = words.enums.iter().map(|e| format!("\"{e}\"")).collect();
    let set_paths: Vec<String> = words.paths.iter().map(|p| format!("{p}=")).collect();
    let header = "# Generated from the scene format's JSON Schema by katoptra_scene::fuzz_dictionaries;\n\
                  # regenerate with `KATOPTRA_BLESS=1 cargo test -p katoptra-scene`.\n";

    let mut scene = header.to_string();
    section(&mut scene, "key", quoted_keys.iter().map(String::as_str));
    section(&mut scene, "enum", quoted_enums.iter().map(String::as_str));
    let json_tokens = ["{", "}", "[", "]", ",", "\\u0000", "\0"];
    section(
        &mut scene,
        "tok",
        json_tokens.into_iter().chain(VALUE_TOKENS),
    );
    section(&mut scene, "set", set_paths.iter().map(String::as_str));

    let mut overrides = header.to_string();
    section(&mut overrides, "set", set_paths.iter().map(String::as_str));
    section(
        &mut overrides,
        "enum",
        words.enums.iter().map(String::as_str),
    );
    let set_tokens = ["\n", "[", "]", ",", "[0,0]", "{}", ".", "="];
    section(
        &mut overrides,
        "tok",
        set_tokens.into_iter().chain(VALUE_TOKENS),
    );

    let mut mesh =
        "# Generated by katoptra_scene::fuzz_dictionaries: OBJ and ASCII STL keywords.\n"
            .to_string();
    section(&mut mesh, "kw", MESH_KEYWORDS);

    vec![
        ("scene.dict", scene),
        ("overrides.dict", overrides),
        ("mesh.dict", mesh),
    ]
}

/// One value per kind of case the schema allows at a `--set` path, as override text: each
/// enum or `const` value; for a number its bounds and the nearest double on the other side
/// of each (`minimum` 0.5 gives `0.5` and `0.49999999999999994`), its default, or `0` and
/// `-1` when unbounded; for an integer its bounds and one past each; both booleans; `x` for
/// a free string; `[]` and an array of the smallest allowed length; `{}` for an object and,
/// for each variant of a tagged `oneOf`, an object holding only the tag
/// (`{"type":"checker"}`); and `null` (removes the field) everywhere.
#[derive(Default)]
struct Probes<'a> {
    by_path: std::collections::BTreeMap<String, BTreeSet<String>>,
    /// (definition, path) pairs already expanded.
    seen: HashSet<(&'a str, String)>,
}

/// A double as JSON text (serde_json's shortest round-trip form: `5e-324`, `2.0`).
fn number(x: f64) -> String {
    Value::from(x).to_string()
}

impl<'a> Probes<'a> {
    fn add(&mut self, path: &str, value: String) {
        self.by_path
            .entry(path.to_string())
            .or_default()
            .insert(value);
    }

    fn walk(&mut self, defs: &'a Map<String, Value>, node: &'a Value, path: &str, level: usize) {
        let Value::Object(node) = node else { return };
        if let Some(default) = node.get("default")
            && !default.is_object()
        {
            self.add(path, default.to_string());
        }
        if let Some(name) = ref_target(node)
            && level < MAX_REF_DEPTH
            && self.seen.insert((name, path.to_string()))
            && let Some(def) = defs.get(name)
        {
            self.walk(defs, def, path, level + 1);
        }
        let words = node
            .get("enum")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
            .chain(node.get("const"))
            .filter_map(Value::as_str);
        let mut is_word = false;
        for word in words {
            self.add(path, word.to_string());
            is_word = true;
        }
        for tag in ["oneOf", "anyOf", "allOf"] {
            for sub in node
                .get(tag)
                .and_then(Value::as_array)
                .into_iter()
                .flatten()
            {
                // A tagged variant: an object whose one `const` property names it.
                if let Some(props) = sub.get("properties").and_then(Value::as_object) {
                    for (key, prop) in props {
                        if let Some(Value::String(c)) = prop.get("const") {
                            self.add(path, serde_json::json!({ key: c }).to_string());
                        }
                    }
                }
                self.walk(defs, sub, path, level);
            }
        }
        let types: Vec<&str> = match node.get("type") {
            Some(Value::String(t)) => vec![t.as_str()],
            Some(Value::Array(ts)) => ts.iter().filter_map(Value::as_str).collect(),
            _ => Vec::new(),
        };
        let bound = |key: &str| node.get(key).and_then(Value::as_f64);
        for t in types {
            match t {
                "number" | "integer" => {
                    // Each bound and the nearest value across it: outside for the inclusive
                    // bounds, inside for the exclusive ones (integers: one past).
                    let mut values = Vec::new();
                    if t == "number" {
                        let across = [
                            ("minimum", f64::next_down as fn(f64) -> f64),
                            ("exclusiveMinimum", f64::next_up),
                            ("maximum", f64::next_up),
                            ("exclusiveMaximum", f64::next_down),
                        ];
                        for (key, step) in across {
                            if let Some(b) = bound(key) {
                                values.extend([number(b), number(step(b))]);
                            }
                        }
                    } else {
                        for (key, step) in [("minimum", -1i128), ("maximum", 1)] {
                            if let Some(b) = node.get(key).and_then(Value::as_i64) {
                                values.extend([b.to_string(), (i128::from(b) + step).to_string()]);
                            }
                        }
                    }
                    if values.is_empty() {
                        values.extend(["0".into(), "-1".into()]);
                    }
                    for v in values {
                        self.add(path, v);
                    }
                }
                "boolean" => {
                    self.add(path, "true".into());
                    self.add(path, "false".into());
                }
                "string" if !is_word => self.add(path, "x".into()),
                "array" => {
                    self.add(path, "[]".into());
                    if let Some(n) = node.get("minItems").and_then(Value::as_u64)
                        && n > 0
                    {
                        let items = vec!["1"; usize::try_from(n).unwrap_or(1).min(8)];
                        self.add(path, format!("[{}]", items.join(",")));
                    }
                    if let Some(items) = node.get("items") {
                        self.walk(defs, items, &format!("{path}[0]"), level);
                    }
                }
                "object" => self.add(path, "{}".into()),
                _ => {}
            }
        }
        if let Some(Value::Object(props)) = node.get("properties") {
            for (key, sub) in props {
                let p = if path.is_empty() {
                    key.clone()
                } else {
                    format!("{path}.{key}")
                };
                self.add(&p, "null".into());
                self.walk(defs, sub, &p, level);
            }
        }
    }
}

/// The `overrides` fuzz target's schema seeds (`fuzz/seeds/overrides-schema/`), as (file
/// name, contents): one file per `--set` path and value of [`Probes`], holding the one line
/// `path=value`, so that every field, enum value and bound of the scene format is an input of
/// its own from the first minute (round 23 found a mesh mirror's `normals` values only after
/// 80 minutes, docs/reliability.md#results). A path into an array names its first element
/// (`world.objects[0].shape`). File names are the path with `[`, `]` as `_`, a dash and the
/// value's index among the path's values.
pub fn fuzz_override_seeds() -> Vec<(String, String)> {
    let (root, defs) = schema_and_defs();
    let mut probes = Probes::default();
    probes.walk(defs, root, "", 0);
    let mut out = Vec::new();
    for (path, values) in probes.by_path.iter().filter(|(p, _)| !p.is_empty()) {
        let stem: String = path
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '.' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        for (i, value) in values.iter().enumerate() {
            out.push((format!("{stem}-{i}"), format!("{path}={value}\n")));
        }
    }
    out
}
