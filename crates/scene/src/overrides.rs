//! `--set path=value` overrides, applied to the parsed JSON before validation.

use crate::error::{SceneError, Seg, dotted, parse_dotted};
use crate::schema::{
    const_alternatives, deref, discriminator, property_names, schema_value, suggest, value_errors,
};
use crate::spec::{MIRROR_KIND_PARAMETERS, MirrorKind};
use serde_json::{Map, Value};

/// Applies `--set` overrides in order. Each is `path=value`: `path` is dotted with `[i]` for
/// array elements and must name a field of the scene format (present in the file or not);
/// `value` is JSON if it parses as JSON, else a string (`camera.stop.position=lens`); for a
/// string field a bare word is always taken as the string; `null` removes the field.
/// Setting one member of an exclusive pair removes the other (`camera.focus_distance_mm` /
/// `camera.sensor.distance_mm`, `camera.stop.f_number` / `camera.stop.radius_mm`);
/// `mirror.kind=X` removes the mirror parameters that do not belong to X;
/// `camera.stop.position=X` removes `offset_mm` unless X is `offset`;
/// `mirror.representation=X` removes `file` and `file_unit_mm` unless X is `file`, and
/// `mesh` when X is `analytic`. Every bad override is reported; the good ones are applied.
pub fn apply_overrides(value: &mut Value, overrides: &[String]) -> Result<(), Vec<SceneError>> {
    let mut errors = Vec::new();
    for o in overrides {
        if let Err(e) = apply_one(value, o) {
            errors.push(e);
        }
    }
    if errors.is_empty() {
        Ok(())
    } else {
        Err(errors)
    }
}

fn flag(path: &str) -> String {
    format!("--set {path}")
}

fn apply_one(doc: &mut Value, spec: &str) -> Result<(), SceneError> {
    let Some((path, raw)) = spec.split_once('=') else {
        return Err(SceneError::new(
            flag(spec),
            "expected path=value (for example camera.stop.f_number=16)",
        ));
    };
    let path = path.trim();
    let Some(segs) = parse_dotted(path) else {
        return Err(SceneError::new(
            flag(path),
            "malformed path (use dots between fields and [i] for array elements, e.g. occluders[0].radius_mm)",
        ));
    };
    let root = schema_value();
    let node = match schema_for_path(root, &segs, doc) {
        Ok(node) => node,
        // `null` removes a field the document has, known to the schema or not: after a
        // union's tag changes, the old variant's fields go this way.
        Err(_) if raw.trim() == "null" && value_at(doc, &segs).is_some() => {
            set_at(doc, &segs, None).map_err(|m| SceneError::new(flag(path), m))?;
            return Ok(());
        }
        Err((bad, candidates)) => {
            let hint = unknown_path_hint(root, &segs, bad, &candidates, doc);
            return Err(SceneError::new(
                flag(path),
                format!("unknown scene path{hint}"),
            ));
        }
    };
    if let Ok(x) = raw.trim().parse::<f64>()
        && !x.is_finite()
        && !expects_string(root, node)
    {
        return Err(SceneError::new(
            flag(path),
            format!("{} is not a finite number", raw.trim()),
        ));
    }
    let parsed = if raw.trim() == "null" {
        None
    } else if let Some(names) = union_tag_names(root, &segs, doc) {
        // A union's tag chooses the variant: any variant's name is a value, not only the
        // one the document has now (`--set world.environment.type=uniform` on a graticule
        // was "must be \"graticule\""); the structural check then names the fields the new
        // variant lacks or does not have.
        let t = raw.trim();
        if !names.iter().any(|n| n == t) {
            let hint = match suggest(t, names.iter().map(String::as_str)) {
                Some(best) => format!("did you mean {best}? "),
                None => String::new(),
            };
            return Err(SceneError::new(
                flag(path),
                format!(
                    "unknown value {t:?} ({hint}expected one of: {})",
                    names.join(", ")
                ),
            ));
        }
        Some(Value::String(t.to_string()))
    } else {
        let value = interpret(root, node, raw);
        let problems = value_errors(node, &value);
        if !problems.is_empty() {
            let message = problems
                .iter()
                .map(|e| {
                    if e.path.is_empty() {
                        e.message.clone()
                    } else {
                        format!("{}: {}", e.path, e.message)
                    }
                })
                .collect::<Vec<_>>()
                .join("; ");
            return Err(SceneError::new(flag(path), message));
        }
        Some(value)
    };
    let is_set = parsed.is_some();
    let new_value = parsed.clone();
    set_at(doc, &segs, new_value).map_err(|m| SceneError::new(flag(path), m))?;
    if is_set {
        side_effects(doc, &dotted(&segs), parsed.as_ref());
    }
    Ok(())
}

/// The value `raw` stands for at a field with schema `node` (not `null`): JSON if it parses
/// as JSON, else the string; for a string field a bare word is always the string.
fn interpret(root: &Value, node: &Value, raw: &str) -> Value {
    match serde_json::from_str::<Value>(raw).ok() {
        Some(Value::String(s)) => Value::String(s),
        Some(v) if !expects_string(root, node) => v,
        _ => Value::String(raw.to_string()),
    }
}

/// The canonical spelling of an override path (`occluders[00].radius_mm` is
/// `occluders[0].radius_mm`); `None` when it is malformed.
pub fn override_path(path: &str) -> Option<String> {
    parse_dotted(path.trim()).map(|segs| dotted(&segs))
}

/// The fields that `--set path=value` removes besides setting `path`, when it applies: the
/// other member of an exclusive pair, the parameters of the other mirror kinds, ... (see
/// [`apply_overrides`]), as canonical dotted paths. Empty for `null`, for a path that is not
/// a scene path, and for a value that removes nothing.
pub fn override_removes(spec: &str) -> Vec<String> {
    let Some((path, raw)) = spec.split_once('=') else {
        return Vec::new();
    };
    let Some(segs) = parse_dotted(path.trim()) else {
        return Vec::new();
    };
    if raw.trim() == "null" {
        return Vec::new();
    }
    let root = schema_value();
    let Ok(node) = schema_for_path(root, &segs, &Value::Null) else {
        return Vec::new();
    };
    let value = interpret(root, node, raw);
    removals(&dotted(&segs), Some(&value))
        .into_iter()
        .map(|(parent, key)| {
            let mut p = parent.join(".");
            if !p.is_empty() {
                p.push('.');
            }
            p.push_str(key);
            p
        })
        .collect()
}

/// The part of `doc` that decides what an override at `path` does: along the path, each
/// object's string fields (a tagged union's tag is one) and each array's length; the node
/// at `path` itself and everything off the path are left out, and a node of the wrong kind
/// for the path (a number where the path goes into an object) is `null`. Two documents with
/// the same scope accept and reject the same values at `path` with the same messages (the
/// did-you-mean hint of an unknown path aside, which may look further). A malformed path's
/// scope is `null`.
pub fn override_scope(doc: &Value, path: &str) -> Value {
    fn scope(node: &Value, segs: &[Seg]) -> Value {
        let Some((first, rest)) = segs.split_first() else {
            return Value::Null;
        };
        match (first, node) {
            (Seg::Key(k), Value::Object(map)) => Value::Object(
                map.iter()
                    .filter_map(|(key, v)| {
                        if key == k {
                            (!rest.is_empty()).then(|| (key.clone(), scope(v, rest)))
                        } else {
                            v.is_string().then(|| (key.clone(), v.clone()))
                        }
                    })
                    .collect(),
            ),
            (Seg::Index(j), Value::Array(items)) => Value::Array(
                items
                    .iter()
                    .enumerate()
                    .map(|(i, v)| if i == *j { scope(v, rest) } else { Value::Null })
                    .collect(),
            ),
            _ => Value::Null,
        }
    }
    match parse_dotted(path.trim()) {
        Some(segs) => scope(doc, &segs),
        None => Value::Null,
    }
}

/// True when the schema node accepts only strings (so a bare word is a string).
fn expects_string(root: &Value, node: &Value) -> bool {
    let node = deref(root, node);
    if node.get("type").and_then(Value::as_str) == Some("string") {
        return true;
    }
    if let Some(alts) = node.get("oneOf").and_then(Value::as_array)
        && let Some(options) = const_alternatives(root, alts)
    {
        return options.iter().all(Value::is_string);
    }
    false
}

/// The properties an object schema (or tagged union) offers at this point, with the node
/// for `key`; for a union the variant named by the document's tag, else any variant.
fn child_by_key<'a>(
    root: &'a Value,
    node: &'a Value,
    key: &str,
    doc: Option<&Value>,
) -> Result<&'a Value, Vec<String>> {
    let node = deref(root, node);
    if let Some(alts) = node.get("oneOf").and_then(Value::as_array)
        && let Some((tag, variants)) = discriminator(root, alts)
    {
        let chosen = doc
            .and_then(|d| d.get(&tag))
            .and_then(Value::as_str)
            .and_then(|t| variants.iter().find(|(n, _)| n == t));
        if let Some((_, variant)) = chosen {
            return variant
                .get("properties")
                .and_then(|p| p.get(key))
                .ok_or_else(|| property_names(variant));
        }
        let mut names: Vec<String> = Vec::new();
        for (_, variant) in &variants {
            if let Some(found) = variant.get("properties").and_then(|p| p.get(key)) {
                return Ok(found);
            }
            for n in property_names(variant) {
                if !names.contains(&n) {
                    names.push(n);
                }
            }
        }
        return Err(names);
    }
    node.get("properties")
        .and_then(|p| p.get(key))
        .ok_or_else(|| property_names(node))
}

/// The document's value at `segs`, if it has one.
fn value_at<'a>(doc: &'a Value, segs: &[Seg]) -> Option<&'a Value> {
    segs.iter().try_fold(doc, |v, seg| match seg {
        Seg::Key(k) => v.get(k),
        Seg::Index(i) => v.get(*i),
    })
}

/// When `segs` ends in the tag of a tagged union (`world.environment.type`,
/// `occluders[0].shape`), the union's variant names.
fn union_tag_names(root: &Value, segs: &[Seg], doc: &Value) -> Option<Vec<String>> {
    let (Seg::Key(last), parent) = segs.split_last()? else {
        return None;
    };
    let node = deref(root, schema_for_path(root, parent, doc).ok()?);
    let alts = node.get("oneOf").and_then(Value::as_array)?;
    let (tag, variants) = discriminator(root, alts)?;
    (tag == *last).then(|| variants.into_iter().map(|(n, _)| n).collect())
}

/// Walks the schema along `segs`; on failure, the index of the first unknown segment and
/// the field names that would have been valid there.
fn schema_for_path<'a>(
    root: &'a Value,
    segs: &[Seg],
    doc: &Value,
) -> Result<&'a Value, (usize, Vec<String>)> {
    let mut node = root;
    let mut here = Some(doc);
    for (i, seg) in segs.iter().enumerate() {
        match seg {
            Seg::Key(k) => {
                node = child_by_key(root, node, k, here).map_err(|names| (i, names))?;
                here = here.and_then(|d| d.get(k));
            }
            Seg::Index(j) => {
                let resolved = deref(root, node);
                node = resolved.get("items").ok_or((i, Vec::new()))?;
                here = here.and_then(|d| d.get(*j));
            }
        }
    }
    Ok(node)
}

fn unknown_path_hint(
    root: &Value,
    segs: &[Seg],
    bad: usize,
    candidates: &[String],
    doc: &Value,
) -> String {
    let Some(Seg::Key(word)) = segs.get(bad) else {
        return if bad > 0 {
            format!(" ({} is not an array)", dotted(&segs[..bad]))
        } else {
            String::new()
        };
    };
    if let Some(best) = suggest(word, candidates.iter().map(String::as_str)) {
        let mut fixed = segs.to_vec();
        fixed[bad] = Seg::Key(best.to_string());
        let full_ok = schema_for_path(root, &fixed, doc).is_ok();
        let shown = if full_ok {
            dotted(&fixed)
        } else {
            dotted(&fixed[..=bad])
        };
        return format!(" (did you mean {shown}?)");
    }
    if candidates.is_empty() {
        String::new()
    } else {
        let prefix = dotted(&segs[..bad]);
        let place = if prefix.is_empty() {
            "the top level".to_string()
        } else {
            prefix
        };
        format!(" ({place} has: {})", candidates.join(", "))
    }
}

/// Sets (or with `None` removes) the value at `segs`, creating missing objects on the way.
fn set_at(doc: &mut Value, segs: &[Seg], value: Option<Value>) -> Result<(), String> {
    let mut node = doc;
    for (i, seg) in segs.iter().enumerate() {
        let last = i + 1 == segs.len();
        let next_is_index = matches!(segs.get(i + 1), Some(Seg::Index(_)));
        match seg {
            Seg::Key(k) => {
                let Value::Object(map) = node else {
                    return Err(format!(
                        "cannot set a field inside {}: it is not an object",
                        describe_prefix(segs, i)
                    ));
                };
                if last {
                    match value {
                        Some(v) => {
                            map.insert(k.clone(), v);
                        }
                        None => {
                            map.remove(k);
                        }
                    }
                    return Ok(());
                }
                if !map.contains_key(k) {
                    if value.is_none() {
                        return Ok(());
                    }
                    if next_is_index {
                        map.insert(k.clone(), Value::Array(Vec::new()));
                    } else {
                        map.insert(k.clone(), Value::Object(Map::new()));
                    }
                }
                node = map.get_mut(k).ok_or("internal error: key vanished")?;
            }
            Seg::Index(j) => {
                let Value::Array(items) = node else {
                    return Err(format!("{} is not an array", describe_prefix(segs, i)));
                };
                let n = items.len();
                if last {
                    match value {
                        Some(v) if *j < n => items[*j] = v,
                        Some(v) if *j == n => items.push(v),
                        Some(_) => {
                            return Err(format!(
                                "{} has {n} element{}; index {j} is out of range (use {n} to append)",
                                describe_prefix(segs, i),
                                if n == 1 { "" } else { "s" }
                            ));
                        }
                        None if *j < n => {
                            items.remove(*j);
                        }
                        None => {}
                    }
                    return Ok(());
                }
                if *j >= n {
                    return Err(format!(
                        "{} has {n} element{}; there is no element {j}",
                        describe_prefix(segs, i),
                        if n == 1 { "" } else { "s" }
                    ));
                }
                node = &mut items[*j];
            }
        }
    }
    Err("empty path".into())
}

fn describe_prefix(segs: &[Seg], i: usize) -> String {
    if i == 0 {
        "the scene".into()
    } else {
        dotted(&segs[..i])
    }
}

fn remove(doc: &mut Value, path: &[&str], key: &str) {
    let mut node = doc;
    for p in path {
        match node.get_mut(*p) {
            Some(n) => node = n,
            None => return,
        }
    }
    if let Value::Object(map) = node {
        map.remove(key);
    }
}

/// What setting `path` (canonical) to `value` removes besides: `(parent path, key)` pairs.
/// The one list that both [`apply_overrides`] and [`override_removes`] follow.
fn removals(path: &str, value: Option<&Value>) -> Vec<(&'static [&'static str], &'static str)> {
    const CAMERA: &[&str] = &["camera"];
    const SENSOR: &[&str] = &["camera", "sensor"];
    const STOP: &[&str] = &["camera", "stop"];
    const MIRROR: &[&str] = &["mirror"];
    match path {
        "camera.focus_distance_mm" => vec![(SENSOR, "distance_mm")],
        "camera.sensor.distance_mm" => vec![(CAMERA, "focus_distance_mm")],
        "camera.stop.f_number" => vec![(STOP, "radius_mm")],
        "camera.stop.radius_mm" => vec![(STOP, "f_number")],
        "camera.stop.position" if value.and_then(Value::as_str) != Some("offset") => {
            vec![(STOP, "offset_mm")]
        }
        "mirror.kind" => match value
            .and_then(Value::as_str)
            .and_then(MirrorKind::from_name)
        {
            Some(kind) => {
                let keep: Vec<&str> = kind.parameters().iter().map(|(n, _)| *n).collect();
                MIRROR_KIND_PARAMETERS
                    .into_iter()
                    .filter(|p| !keep.contains(p))
                    .map(|p| (MIRROR, p))
                    .collect()
            }
            None => Vec::new(),
        },
        "mirror.representation" => {
            let r = value.and_then(Value::as_str).unwrap_or_default();
            let mut out = Vec::new();
            if r != "file" {
                out.push((MIRROR, "file"));
                out.push((MIRROR, "file_unit_mm"));
            }
            if r == "analytic" {
                out.push((MIRROR, "mesh"));
            }
            out
        }
        _ => Vec::new(),
    }
}

fn side_effects(doc: &mut Value, path: &str, value: Option<&Value>) {
    for (parent, key) in removals(path, value) {
        remove(doc, parent, key);
    }
}
