//! The libFuzzer dictionaries of the fuzz targets (`fuzz/dicts/`, docs/reliability.md,
//! "Fuzzing"), generated from the scene format's JSON Schema so that a key or enum value added
//! to the format reaches the fuzzers. libFuzzer splices these tokens into its mutations, so
//! inputs keep the structure the parser expects and reach validation sooner.
//!
//! - `scene.dict`: every key (as `"key":`), every string enum value (as `"value"`), JSON
//!   tokens, and the dotted `--set` paths (as `path=`);
//! - `overrides.dict`: the dotted paths (as `path=`), the enum values and value tokens;
//! - `mesh.dict`: OBJ and ASCII STL keywords.
//!
//! `crates/scene/tests/docs.rs` compares the files with this output;
//! `KATOPTRA_BLESS=1 cargo test -p katoptra-scene` rewrites them.

use crate::schema::schema_value;
use serde_json::{Map, Value};
use std::collections::{BTreeSet, HashSet};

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
        if let Some(name) = node
            .get("$ref")
            .and_then(Value::as_str)
            .and_then(|r| r.rsplit('/').next())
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

/// The three dictionaries as (file name in `fuzz/dicts/`, contents).
pub fn fuzz_dictionaries() -> Vec<(&'static str, String)> {
    let root = schema_value();
    let empty = Map::new();
    let defs = ["$defs", "definitions"]
        .iter()
        .find_map(|k| root.get(*k).and_then(Value::as_object))
        .unwrap_or(&empty);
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
