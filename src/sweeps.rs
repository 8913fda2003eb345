//! The sweep specs shipped in `sweeps/`, embedded in the binary: what `reproduce` runs and
//! the bench and its peers measure.

/// The sweeps `reproduce` runs, in order, as shipped in `sweeps/`.
pub const SWEEPS: [(&str, &str); 24] = [
    ("paper-1d", include_str!("../sweeps/paper-1d.toml")),
    ("paper-1d-12x6", include_str!("../sweeps/paper-1d-12x6.toml")),
    ("paper-2d", include_str!("../sweeps/paper-2d.toml")),
    ("success-1d", include_str!("../sweeps/success-1d.toml")),
    ("success-2d", include_str!("../sweeps/success-2d.toml")),
    ("rules", include_str!("../sweeps/rules.toml")),
    ("rules-2d", include_str!("../sweeps/rules-2d.toml")),
    ("paper-sigma-1d", include_str!("../sweeps/paper-sigma-1d.toml")),
    ("paper-exact-1d", include_str!("../sweeps/paper-exact-1d.toml")),
    ("paper-exact-12x6", include_str!("../sweeps/paper-exact-12x6.toml")),
    ("paper-exact-2d", include_str!("../sweeps/paper-exact-2d.toml")),
    ("adaptive-1d", include_str!("../sweeps/adaptive-1d.toml")),
    ("adaptive-2d", include_str!("../sweeps/adaptive-2d.toml")),
    ("interference-1d", include_str!("../sweeps/interference-1d.toml")),
    ("interference-2d", include_str!("../sweeps/interference-2d.toml")),
    ("map-1d", include_str!("../sweeps/map-1d.toml")),
    ("map-2d", include_str!("../sweeps/map-2d.toml")),
    ("map-12x6", include_str!("../sweeps/map-12x6.toml")),
    ("paper-icub", include_str!("../sweeps/paper-icub.toml")),
    ("success-icub", include_str!("../sweeps/success-icub.toml")),
    ("paper-exact-icub", include_str!("../sweeps/paper-exact-icub.toml")),
    ("paper-humanoid", include_str!("../sweeps/paper-humanoid.toml")),
    ("success-humanoid", include_str!("../sweeps/success-humanoid.toml")),
    ("paper-exact-humanoid", include_str!("../sweeps/paper-exact-humanoid.toml")),
];

/// The scaling-law sweeps (bodies of 10 to 1,024 nodes a layer) that `reproduce --all` runs
/// after [`SWEEPS`], as shipped in `sweeps/`: too long for the default `reproduce`.
pub const SCALE_SWEEPS: [(&str, &str); 4] = [
    ("scale-1d", include_str!("../sweeps/scale-1d.toml")),
    ("scale-1d-paper-arm", include_str!("../sweeps/scale-1d-paper-arm.toml")),
    ("scale-2d", include_str!("../sweeps/scale-2d.toml")),
    ("scale-2d-paper-arm", include_str!("../sweeps/scale-2d-paper-arm.toml")),
];
