//! The pure lowering of a [`Program`] to clarabel's standard form: cones, A, b, q
//! ([`Lowered`], [`lower`], [`lower_with`]), and the coefficient rows and Gram matrices the
//! validator reads back (`identity_rows`, `gram_matrix`).
//!
//! Standard form: minimise q'x subject to s = b − A x ∈ K, with K (in this order) — before
//! the optional elimination of coefficient rows described at [`lower_with`]:
//! - `ZeroConeT`: one row per monomial of every SOS identity p − m'Qm (coefficient matching),
//!   of every polynomial equality, and every linear equality;
//! - `NonnegativeConeT`: linear inequalities, and the cap of a Gram margin (t ≤ cap);
//! - one `PSDTriangleConeT(k)` per Gram block: s = svec(Q − t·I) (see [`super::svec`]), t the
//!   Gram margin (a variable, a constant, or 0).
//!
//! A function of the program alone: this module must never call clarabel's solver, never
//! import the validator or the driver, and never decide that a certificate is valid.

use std::collections::HashMap;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{NonnegativeConeT, PSDTriangleConeT, SupportedConeT, ZeroConeT};
use nalgebra::DMatrix;

use crate::poly::Monomial;

use super::expr::{DecisionVar, LinExpr};
use super::program::{GramMargin, Program};
use super::svec;

/// The assembled standard form (exposed for tests and diagnostics).
#[derive(Debug, Clone)]
pub struct Lowered {
    /// Constraint matrix A (m × n), over the solver's variables.
    pub a: CscMatrix<f64>,
    /// Right-hand side b.
    pub b: Vec<f64>,
    /// Linear cost q.
    pub q: Vec<f64>,
    /// Cones, in row order.
    pub cones: Vec<SupportedConeT<f64>>,
    /// Number of zero-cone rows.
    pub n_equality_rows: usize,
    /// Program variable of each solver variable.
    pub kept: Vec<usize>,
    /// Eliminated program variables v = −(rest)/c, with `rest` over program variables that
    /// are all kept.
    pub eliminated: Vec<(usize, LinExpr, f64)>,
    /// Number of program decision variables.
    pub n_program: usize,
}

impl Lowered {
    /// The program's decision vector from the solver's.
    pub fn recover(&self, solver_x: &[f64]) -> Vec<f64> {
        let mut x = vec![0.0; self.n_program];
        for (k, &v) in self.kept.iter().enumerate() {
            x[v] = solver_x.get(k).copied().unwrap_or(f64::NAN);
        }
        for (v, rest, c) in &self.eliminated {
            x[*v] = -rest.eval(&x) / c;
        }
        x
    }
}

/// Triplet accumulator for A, and b, over solver variables.
struct Rows<'a> {
    i: Vec<usize>,
    j: Vec<usize>,
    v: Vec<f64>,
    b: Vec<f64>,
    /// solver index of each program variable (None: eliminated)
    map: &'a [Option<usize>],
}

impl Rows<'_> {
    /// Appends a row with A = sign·a, b = `b`, for the affine expression's terms a.
    fn push_row(&mut self, e: &LinExpr, sign: f64, b: f64) {
        let row = self.b.len();
        for &(var, c) in e.terms() {
            if let Some(Some(col)) = self.map.get(var.index()) {
                self.i.push(row);
                self.j.push(*col);
                self.v.push(sign * c);
            }
        }
        self.b.push(b);
    }

    /// Appends the row for `e == 0` (A row = a, b = −c) or, with `negate`, for `e ≥ 0`
    /// (s = c + a'x ≥ 0: A row = −a, b = c).
    fn push(&mut self, e: &LinExpr, negate: bool) {
        if negate {
            self.push_row(e, -1.0, e.constant_part());
        } else {
            self.push_row(e, 1.0, -e.constant_part());
        }
    }

    /// Adds a·x_var to the last row.
    fn add_to_last(&mut self, var: usize, a: f64) {
        if let (Some(Some(col)), Some(row)) = (self.map.get(var), self.b.len().checked_sub(1)) {
            self.i.push(row);
            self.j.push(*col);
            self.v.push(a);
        }
    }
}

/// Coefficient expressions of p − m'Qm, one per monomial of p's support and of the basis
/// products, in the fixed monomial order.
pub(crate) fn identity_rows(prog: &Program, sos_index: usize) -> Vec<(Monomial, LinExpr)> {
    let c = &prog.sos[sos_index];
    let g = &prog.grams[c.gram.0];
    // gather every term per monomial first, merge once (no quadratic re-merging)
    let mut rows: HashMap<Monomial, (f64, Vec<(DecisionVar, f64)>)> =
        HashMap::with_capacity(c.poly.terms().count() + svec::len(g.size()));
    for (m, e) in c.poly.terms() {
        let entry = rows.entry(*m).or_default();
        entry.0 += e.constant_part();
        entry.1.extend_from_slice(e.terms());
    }
    for j in 0..g.size() {
        for i in 0..=j {
            let coeff = if i == j { -1.0 } else { -2.0 };
            let m = g.basis[i].mul(&g.basis[j]);
            rows.entry(m).or_default().1.push((g.entry(i, j), coeff));
        }
    }
    let mut out: Vec<(Monomial, LinExpr)> = rows
        .into_iter()
        .map(|(m, (c0, terms))| (m, LinExpr::from_terms(c0, terms)))
        .collect();
    out.sort_by_key(|a| a.0);
    out
}

/// The coefficient rows of every SOS identity, per identity (see [`identity_rows`]).
type Identities = Vec<Vec<(Monomial, LinExpr)>>;

/// Pivots of the elimination: (SOS index, row index) → (variable, its coefficient).
type Pivots = HashMap<(usize, usize), (usize, f64)>;

/// How often each program variable occurs outside the PSD rows (identity rows, equalities,
/// inequalities, the objective and a variable Gram margin).
fn occurrences(prog: &Program, identities: &Identities) -> Vec<u32> {
    let mut count = vec![0u32; prog.n_decision()];
    let mut note = |e: &LinExpr| {
        for &(v, _) in e.terms() {
            if let Some(c) = count.get_mut(v.index()) {
                *c += 1;
            }
        }
    };
    for rows in identities {
        rows.iter().for_each(|(_, e)| note(e));
    }
    prog.poly_eqs
        .iter()
        .for_each(|eq| eq.difference.terms().for_each(|(_, e)| note(e)));
    prog.lin_eqs.iter().for_each(|c| note(&c.expr));
    prog.lin_ges.iter().for_each(|c| note(&c.expr));
    note(&prog.objective);
    if let Some(GramMargin::Variable { var, .. }) = prog.margin {
        note(&LinExpr::var(var));
    }
    count
}

/// Each identity row's pivot: of its own Gram entries that occur nowhere else, the one with
/// the largest coefficient.
fn pivots(prog: &Program, identities: &Identities, count: &[u32]) -> Pivots {
    let mut pivot = HashMap::new();
    for (k, rows) in identities.iter().enumerate() {
        let g = &prog.grams[prog.sos[k].gram.0];
        let own = g.first..g.first + svec::len(g.size());
        for (r, (_, e)) in rows.iter().enumerate() {
            let choice = e
                .terms()
                .iter()
                .filter(|(v, c)| own.contains(&v.index()) && count[v.index()] == 1 && *c != 0.0)
                .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()));
            if let Some(&(v, c)) = choice {
                pivot.insert((k, r), (v.index(), c));
            }
        }
    }
    pivot
}

/// The program's variables split by the pivots.
struct Split {
    /// Solver index of each program variable (`None`: eliminated).
    map: Vec<Option<usize>>,
    /// Program variable of each solver variable.
    kept: Vec<usize>,
    /// Each eliminated variable's row without it, and its coefficient there.
    eliminated: HashMap<usize, (LinExpr, f64)>,
}

/// Eliminates each pivot's variable (v = −rest/c); the others are kept, in order.
fn split_variables(n: usize, identities: &Identities, pivot: &Pivots) -> Split {
    let mut map: Vec<Option<usize>> = vec![None; n];
    let mut eliminated: HashMap<usize, (LinExpr, f64)> = HashMap::new();
    for (&(k, r), &(v, c)) in pivot {
        let mut rest = identities[k][r].1.clone();
        rest.add_scaled(&LinExpr::term(DecisionVar(v), c), -1.0);
        eliminated.insert(v, (rest, c));
    }
    let mut kept = Vec::with_capacity(n - eliminated.len());
    for (v, slot) in map.iter_mut().enumerate() {
        if !eliminated.contains_key(&v) {
            *slot = Some(kept.len());
            kept.push(v);
        }
    }
    Split {
        map,
        kept,
        eliminated,
    }
}

/// The zero-cone rows (SOS identities' rows without a pivot, polynomial and linear
/// equalities), then the nonnegative-cone rows (e ≥ 0, and the margin cap t ≤ cap as
/// cap − t ≥ 0): how many of each.
fn push_linear_rows(
    rows: &mut Rows<'_>,
    prog: &Program,
    identities: &Identities,
    pivot: &Pivots,
) -> (usize, usize) {
    for (k, id_rows) in identities.iter().enumerate() {
        for (r, (_, e)) in id_rows.iter().enumerate() {
            if !pivot.contains_key(&(k, r)) {
                rows.push(e, false);
            }
        }
    }
    for eq in &prog.poly_eqs {
        for (_, e) in eq.difference.terms() {
            rows.push(e, false);
        }
    }
    for eq in &prog.lin_eqs {
        rows.push(&eq.expr, false);
    }
    let n_eq = rows.b.len();
    for ge in &prog.lin_ges {
        rows.push(&ge.expr, true);
    }
    if let Some(GramMargin::Variable { var, cap }) = prog.margin {
        let e = &LinExpr::constant(cap) - &LinExpr::var(var);
        rows.push(&e, true);
    }
    (n_eq, rows.b.len() - n_eq)
}

/// The PSD-cone rows of every Gram block: s = svec(Q − t I) = b − A x, an eliminated entry
/// carried by its row's other terms.
fn push_psd_rows(rows: &mut Rows<'_>, prog: &Program, eliminated: &HashMap<usize, (LinExpr, f64)>) {
    let fixed_margin = match prog.margin {
        Some(GramMargin::Fixed(t)) => t,
        _ => 0.0,
    };
    for g in &prog.grams {
        let k = g.size();
        for j in 0..k {
            for i in 0..=j {
                let var = g.entry(i, j).index();
                let sc = svec::scale(i, j);
                // the diagonal of a fixed margin: s_ii = Q_ii − t
                let shift = if i == j { -fixed_margin } else { 0.0 };
                match eliminated.get(&var) {
                    // s = sc·Q = −(sc/c)·rest = b − A x: A = (sc/c)·rest, b = −(sc/c)·rest₀
                    Some((rest, c)) => {
                        rows.push_row(rest, sc / c, -(sc / c) * rest.constant_part() + shift)
                    }
                    None => rows.push_row(&LinExpr::var(DecisionVar(var)), -sc, shift),
                }
                if let (true, Some(GramMargin::Variable { var: t, .. })) = (i == j, prog.margin) {
                    rows.add_to_last(t.index(), 1.0);
                }
            }
        }
    }
}

/// The cones in row order: zero, nonnegative, one PSD triangle per non-empty Gram block.
fn cones(prog: &Program, n_eq: usize, n_nonneg: usize) -> Vec<SupportedConeT<f64>> {
    let mut cones = Vec::new();
    if n_eq > 0 {
        cones.push(ZeroConeT(n_eq));
    }
    if n_nonneg > 0 {
        cones.push(NonnegativeConeT(n_nonneg));
    }
    for g in &prog.grams {
        if g.size() > 0 {
            cones.push(PSDTriangleConeT(g.size()));
        }
    }
    cones
}

/// Assembles the standard form of `prog`.
///
/// With `eliminate`, each coefficient-matching row of an SOS identity solves for one of its
/// own Gram entries (one that occurs nowhere else), which then leaves both the variables
/// and the zero cone: its PSD row carries the row's other terms instead. The solver sees a
/// smaller KKT system; [`Lowered::recover`] rebuilds the full decision vector, and
/// validation runs on that, exactly as without elimination.
pub fn lower_with(prog: &Program, eliminate: bool) -> Lowered {
    let n = prog.n_decision();
    let identities: Identities = (0..prog.sos.len())
        .map(|k| identity_rows(prog, k))
        .collect();
    let count = occurrences(prog, &identities);
    let pivot = if eliminate {
        pivots(prog, &identities, &count)
    } else {
        HashMap::new()
    };
    let split = split_variables(n, &identities, &pivot);
    let mut rows = Rows {
        i: Vec::new(),
        j: Vec::new(),
        v: Vec::new(),
        b: Vec::new(),
        map: &split.map,
    };
    let (n_eq, n_nonneg) = push_linear_rows(&mut rows, prog, &identities, &pivot);
    push_psd_rows(&mut rows, prog, &split.eliminated);
    let m = rows.b.len();
    let nk = split.kept.len();
    let a = CscMatrix::new_from_triplets(m, nk, rows.i, rows.j, rows.v);
    let mut q = vec![0.0; nk];
    for &(var, c) in prog.objective.terms() {
        if let Some(Some(col)) = split.map.get(var.index()) {
            q[*col] += c;
        }
    }
    let mut eliminated: Vec<(usize, LinExpr, f64)> = split
        .eliminated
        .into_iter()
        .map(|(v, (r, c))| (v, r, c))
        .collect();
    eliminated.sort_by_key(|e| e.0);
    Lowered {
        a,
        b: rows.b,
        q,
        cones: cones(prog, n_eq, n_nonneg),
        n_equality_rows: n_eq,
        kept: split.kept,
        eliminated,
        n_program: n,
    }
}

/// Assembles the standard form of `prog` without elimination (every Gram entry a solver
/// variable, every coefficient row in the zero cone).
pub fn lower(prog: &Program) -> Lowered {
    lower_with(prog, false)
}

/// Q from the decision vector, for a block of size k whose entry (0,0) is at `first`.
pub(crate) fn gram_matrix(x: &[f64], first: usize, k: usize) -> DMatrix<f64> {
    DMatrix::from_fn(k, k, |i, j| {
        x.get(first + svec::index(i, j))
            .copied()
            .unwrap_or(f64::NAN)
    })
}
