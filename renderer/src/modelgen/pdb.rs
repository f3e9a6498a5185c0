//! Just enough of the PDB format for molecular surfaces: heavy atoms of the first
//! model, with van der Waals radii, and the Cα trace per chain.

use std::path::Path;

use crate::error::{RenderError, Result};

#[derive(Clone, Debug, PartialEq)]
pub struct Atom {
    pub name: String,
    pub residue: String,
    pub chain: char,
    pub residue_number: i32,
    pub element: String,
    pub position: [f64; 3],
}

impl Atom {
    /// Bondi's van der Waals radius (Å) by element; 1.7 Å (carbon) for others.
    pub fn radius(&self) -> f64 {
        match self.element.as_str() {
            "H" => 1.20,
            "C" => 1.70,
            "N" => 1.55,
            "O" => 1.52,
            "S" => 1.80,
            "P" => 1.80,
            "SE" => 1.90,
            "F" => 1.47,
            "CL" => 1.75,
            "BR" => 1.85,
            "I" => 1.98,
            _ => 1.70,
        }
    }
}

/// Residue names of water, left out of surfaces.
const WATER: [&str; 6] = ["HOH", "WAT", "SOL", "TIP", "TIP3", "DOD"];
/// Residue names of common ions (as HETATM), left out of surfaces.
const IONS: [&str; 7] = ["NA", "CL", "K", "MG", "CA", "ZN", "SOD"];

/// Parses ATOM/HETATM records of the first MODEL, leaving out hydrogens, solvent,
/// ions and alternate locations other than the first.
pub fn parse_pdb(text: &str, file: &Path) -> Result<Vec<Atom>> {
    let mut atoms = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.starts_with("ENDMDL") {
            break;
        }
        if !(line.starts_with("ATOM") || line.starts_with("HETATM")) {
            continue;
        }
        let err = |m: &str| RenderError::Model {
            file: file.to_path_buf(),
            line: Some(i + 1),
            message: m.to_string(),
        };
        let col = |a: usize, b: usize| line.get(a..b.min(line.len())).unwrap_or("").trim();
        if line.len() < 54 {
            return Err(err("ATOM record shorter than 54 columns (no coordinates)"));
        }
        let alt = line.as_bytes()[16];
        if alt != b' ' && alt != b'A' {
            continue;
        }
        let name = col(12, 16).to_string();
        let residue = col(17, 21).to_string();
        if WATER.contains(&residue.as_str()) || (line.starts_with("HETATM") && IONS.contains(&residue.as_str())) {
            continue;
        }
        let coord = |a, b| -> Result<f64> {
            col(a, b)
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(&format!("coordinate `{}` is not a finite number", col(a, b))))
        };
        let position = [coord(30, 38)?, coord(38, 46)?, coord(46, 54)?];
        let element = match col(76, 78) {
            "" => name
                .trim_start_matches(|c: char| c.is_ascii_digit())
                .chars()
                .take(1)
                .collect::<String>(),
            e => e.to_ascii_uppercase(),
        };
        if element == "H" || element == "D" {
            continue;
        }
        atoms.push(Atom {
            name,
            residue,
            chain: line.as_bytes().get(21).map(|&c| c as char).unwrap_or(' '),
            residue_number: col(22, 26).parse().unwrap_or(0),
            element,
            position,
        });
    }
    if atoms.is_empty() {
        return Err(RenderError::Model {
            file: file.to_path_buf(),
            line: None,
            message: "no heavy atoms in ATOM/HETATM records".into(),
        });
    }
    Ok(atoms)
}

/// Cα positions per continuous chain: a new trace starts at a chain change or where
/// consecutive Cα atoms are more than 4.2 Å apart (a gap in the structure).
pub fn ca_traces(atoms: &[Atom]) -> Vec<Vec<[f64; 3]>> {
    let mut traces: Vec<Vec<[f64; 3]>> = Vec::new();
    let mut last: Option<(char, [f64; 3])> = None;
    for a in atoms.iter().filter(|a| a.name == "CA" && a.element == "C") {
        let new_trace = match last {
            None => true,
            Some((chain, p)) => chain != a.chain || dist(p, a.position) > 4.2,
        };
        if new_trace {
            traces.push(Vec::new());
        }
        traces.last_mut().expect("pushed above").push(a.position);
        last = Some((a.chain, a.position));
    }
    traces.retain(|t| t.len() >= 2);
    traces
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "\
ATOM      1  N   MET A   1      -1.000   2.000   3.000  1.00  0.00           N
ATOM      2  CA  MET A   1       0.000   0.000   0.000  1.00  0.00           C
ATOM      3 HA   MET A   1       0.500   0.000   0.000  1.00  0.00
ATOM      4  CA AGLY A   2       3.800   0.000   0.000  1.00  0.00           C
ATOM      5  CA BGLY A   2       3.900   0.000   0.000  1.00  0.00           C
HETATM    6  O   HOH A 101       9.000   9.000   9.000  1.00  0.00           O
ATOM      7  CA  ALA B   1      20.000   0.000   0.000  1.00  0.00           C
ATOM      8  CA  ALA B   2      23.800   0.000   0.000  1.00  0.00           C
ENDMDL
ATOM      9  CA  ALA B   3      99.000   0.000   0.000  1.00  0.00           C
";

    #[test]
    fn parses_heavy_atoms_of_the_first_model() {
        let atoms = parse_pdb(TEXT, Path::new("t.pdb")).unwrap();
        let names: Vec<_> = atoms.iter().map(|a| a.name.as_str()).collect();
        assert_eq!(
            names,
            ["N", "CA", "CA", "CA", "CA"],
            "no H, no altloc B, no water, nothing after ENDMDL"
        );
        assert_eq!(atoms[0].radius(), 1.55);
        assert_eq!(atoms[2].position, [3.8, 0.0, 0.0]);
    }

    #[test]
    fn traces_split_at_chains() {
        let atoms = parse_pdb(TEXT, Path::new("t.pdb")).unwrap();
        let t = ca_traces(&atoms);
        assert_eq!(t.len(), 2);
        assert_eq!(t[0].len(), 2);
        assert_eq!(t[1].len(), 2);
    }

    #[test]
    fn bad_coordinates_name_the_line() {
        let e = parse_pdb(
            "ATOM      1  N   MET A   1      -1.000     nan   3.000\n",
            Path::new("t.pdb"),
        )
        .unwrap_err();
        assert!(e.to_string().contains("t.pdb:1"), "{e}");
        assert!(parse_pdb("REMARK nothing\n", Path::new("t.pdb")).is_err());
    }
}
