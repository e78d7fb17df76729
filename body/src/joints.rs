//! The SMPL-24 joint set (the topology every model here uses and evaluation reports in).

/// Joint names in SMPL order.
pub const SMPL24_NAMES: [&str; 24] = [
    "Pelvis",
    "L_Hip",
    "R_Hip",
    "Spine1",
    "L_Knee",
    "R_Knee",
    "Spine2",
    "L_Ankle",
    "R_Ankle",
    "Spine3",
    "L_Foot",
    "R_Foot",
    "Neck",
    "L_Collar",
    "R_Collar",
    "Head",
    "L_Shoulder",
    "R_Shoulder",
    "L_Elbow",
    "R_Elbow",
    "L_Wrist",
    "R_Wrist",
    "L_Hand",
    "R_Hand",
];

/// Kinematic tree: the parent of each joint (SMPL's `kintree_table[0]`); the pelvis is the root.
pub const SMPL24_PARENTS: [Option<usize>; 24] = [
    None,
    Some(0),
    Some(0),
    Some(0),
    Some(1),
    Some(2),
    Some(3),
    Some(4),
    Some(5),
    Some(6),
    Some(7),
    Some(8),
    Some(9),
    Some(9),
    Some(9),
    Some(12),
    Some(13),
    Some(14),
    Some(16),
    Some(17),
    Some(18),
    Some(19),
    Some(20),
    Some(21),
];

pub const PELVIS: usize = 0;
pub const L_HIP: usize = 1;
pub const R_HIP: usize = 2;
pub const SPINE1: usize = 3;
pub const L_KNEE: usize = 4;
pub const R_KNEE: usize = 5;
pub const SPINE2: usize = 6;
pub const L_ANKLE: usize = 7;
pub const R_ANKLE: usize = 8;
pub const SPINE3: usize = 9;
pub const L_FOOT: usize = 10;
pub const R_FOOT: usize = 11;
pub const NECK: usize = 12;
pub const L_COLLAR: usize = 13;
pub const R_COLLAR: usize = 14;
pub const HEAD: usize = 15;
pub const L_SHOULDER: usize = 16;
pub const R_SHOULDER: usize = 17;
pub const L_ELBOW: usize = 18;
pub const R_ELBOW: usize = 19;
pub const L_WRIST: usize = 20;
pub const R_WRIST: usize = 21;
pub const L_HAND: usize = 22;
pub const R_HAND: usize = 23;

/// Index of a joint by its SMPL name.
pub fn smpl24_index(name: &str) -> Option<usize> {
    SMPL24_NAMES.iter().position(|n| *n == name)
}

/// Whether `names`/`parents` describe the SMPL-24 topology (names compared case-insensitively).
pub fn is_smpl24(names: &[String], parents: &[Option<usize>]) -> bool {
    names.len() == 24
        && parents == SMPL24_PARENTS
        && names.iter().zip(SMPL24_NAMES).all(|(a, b)| a.eq_ignore_ascii_case(b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parents_precede_children_and_names_are_unique() {
        for (j, p) in SMPL24_PARENTS.iter().enumerate() {
            if let Some(p) = p {
                assert!(*p < j);
            } else {
                assert_eq!(j, 0);
            }
        }
        for (i, a) in SMPL24_NAMES.iter().enumerate() {
            assert_eq!(smpl24_index(a), Some(i));
        }
        assert_eq!(SMPL24_NAMES[L_ELBOW], "L_Elbow");
        assert_eq!(SMPL24_PARENTS[L_WRIST], Some(L_ELBOW));
    }
}
