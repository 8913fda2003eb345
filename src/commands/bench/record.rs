//! The bench's records: one JSON object a line, as `bench --out` and benches/peers/compare.py
//! write them, read back field by field.

/// The value of `"name": ...` in a one-line JSON object (a string without escapes, or a
/// number), as the bench's and compare.py's files write them.
pub(crate) fn read_field(line: &str, name: &str) -> Option<String> {
    let at = line.find(&format!("\"{name}\": "))? + name.len() + 4;
    let rest = &line[at..];
    Some(match rest.strip_prefix('"') {
        Some(q) => q[..q.find('"')?].to_string(),
        None => rest[..rest.find([',', '}']).unwrap_or(rest.len())].trim().to_string(),
    })
}
