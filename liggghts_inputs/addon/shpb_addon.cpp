/* SPDX-License-Identifier: GPL-2.0-or-later
 *
 * shpb_addon.cpp -- the SHPB kit's model (Supel & Zawada contact elements) as a LIGGGHTS fix.
 *
 * Copyright (C) the shpbkit authors.  This file extends LIGGGHTS-PUBLIC (GPL-2.0-or-later; it
 * includes its headers and derives from its Fix class) and is distributed under the same licence:
 * you can redistribute it and/or modify it under the terms of the GNU General Public License as
 * published by the Free Software Foundation, either version 2 of the License, or (at your option)
 * any later version.  It comes WITHOUT ANY WARRANTY.
 *
 * The kit ships this source and compiles it on the user's machine (liggghts_inputs/addon.py)
 * against Debian's libliggghts-dev headers; no LIGGGHTS rebuild.
 *
 * What it is: ``fix ID all shpb/model`` (registered in the running instance's style map by
 * shpb_register()).  In post_force, after LIGGGHTS's own force evaluation (there is no pair
 * style; LIGGGHTS integrates: fix nve for the bar elements, fix nve/sphere for the grains), it
 * evaluates every interaction of the model with YADE's formulas:
 *
 *   geometry  Ig2_Sphere_Sphere_ScGeom(6D) (avoidGranularRatcheting: contact-point arms
 *             (r - pen/2) n, which corrects the arm of a bond across a gap) and
 *             Ig2_Box_Sphere_ScGeom(6D) for a bar face (a flat face of half-thickness a/2 and
 *             half-height H: the YADE Box), shear rotated with the contact (ScGeom::rotate);
 *   law       Law2_ScGeom6D_CohFrictPhys_CohesionMoment (no moment law): Fn = kn (un - unp),
 *             incremental shear spring, Coulomb cap tan(phi) Fn (+ adhesion), plastic
 *             dissipation booked as friction work, force and torque applied at YADE's contact
 *             point;
 *   criterion the kit's parabolic criterion on every intact specimen bond after the force
 *             evaluation (shpbkit/criterion.py: N >= S_t or tau^2 >= (m-1) S_t (S_t - N)); a
 *             failed bond continues as a cohesionless frictional contact, as
 *             yade_scripts/yade_adapter.Scene.fail does it (its energy change booked);
 *   contacts  new grain-grain contacts (cell search over the grains), grain-face contacts, the
 *             striker-bar contact; a pair that has an interaction (bond) never gets a second one:
 *             bonded pairs are excluded here, not by atom types.
 *
 * It records every step (gauge strains, P1, P2, face positions, gauge-link velocities) and at
 * snapshots (grain state, intact bonds, energies) into buffers that Python reads through the
 * extern "C" functions at the end of this file after each native ``run N``.
 *
 * A post_force call at a time step already evaluated (the setup of a later ``run N pre no``)
 * re-applies the cached forces of that step and changes no state: chunked runs equal one run.
 */
#define private public   /* Modify::fix_map is private in 3.8; the style map is how a fix style is added */
#include "modify.h"
#undef private
#include "lammps.h"
#include "atom.h"
#include "update.h"
#include "domain.h"
#include "comm.h"
#include "error.h"
#include "fix.h"
#include <mpi.h>
#include <cmath>
#include <cstring>
#include <cstdio>
#include <cstdint>
#include <map>
#include <unordered_map>
#include <string>
#include <vector>
#include <algorithm>
#include <array>

using namespace LAMMPS_NS;

namespace {

struct V3 {
  double x, y, z;
  V3() : x(0), y(0), z(0) {}
  V3(double a, double b, double c) : x(a), y(b), z(c) {}
};
inline V3 operator+(const V3& a, const V3& b) { return V3(a.x + b.x, a.y + b.y, a.z + b.z); }
inline V3 operator-(const V3& a, const V3& b) { return V3(a.x - b.x, a.y - b.y, a.z - b.z); }
inline V3 operator-(const V3& a) { return V3(-a.x, -a.y, -a.z); }
inline V3 operator*(const V3& a, double s) { return V3(a.x * s, a.y * s, a.z * s); }
inline V3 operator*(double s, const V3& a) { return V3(s * a.x, s * a.y, s * a.z); }
inline double dot(const V3& a, const V3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline V3 cross(const V3& a, const V3& b) {
  return V3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
inline double sqn(const V3& a) { return dot(a, a); }
inline double nrm(const V3& a) { return std::sqrt(sqn(a)); }

enum Geom { SPHERE_SPHERE = 0, BOX_SPHERE = 1 };
// energy classes of an interaction (postprocess.schema energy terms)
enum Cls { C_STRIKER = 0, C_INCIDENT = 1, C_TRANSMITTED = 2, C_SPECIMEN = 3, C_CONTACTS = 4 };
enum Role { R_STRIKER = 0, R_INCIDENT = 1, R_TRANSMITTED = 2, R_GRAIN = 3 };

struct Inter {
  int t1 = 0, t2 = 0;          // atom tags: id1, id2 of YADE's interaction (id1 = the box for a face)
  int geom = SPHERE_SPHERE;
  int cls = C_CONTACTS;
  int bond = -1;               // specimen bond index (model order), -1 otherwise
  double kn = 0, ks = 0, tanphi = 0;
  double normalAdhesion = 0, shearAdhesion = 0;  // BIG for links and intact bonds
  bool cohesionBroken = true;
  bool hasGeom = false;        // YADE: c->geom exists (isNew = !hasGeom)
  bool fresh = true;           // YADE: isFresh (shear force reset at the first law call)
  bool unpPending = false;     // bond: unp = penetration depth at the first evaluation (stress-free)
  double unp = 0;
  V3 normal, shear, fn, cp;
  double pen = 0;
  bool real = true;
};

// The kit's parabolic criterion (shpbkit/criterion.py, one formula): fails if N >= S_t or
// tau^2 >= env (S_t - N), env = (m - 1) S_t; mode 0 tensile if N > 0 and N/S_t >= tau/tau_0
// (tau_0 = sqrt(m - 1) S_t), else 1 shear.  N tension positive [N], tau2 = tau^2 [N^2].
inline bool violated(double N, double tau2, double St, double env) {
  return (N >= St) || (tau2 >= env * (St - N));
}
inline int failure_mode(double N, double tau, double St, double bm) {
  return (N > 0 && N / St >= tau / (std::sqrt(bm) * St)) ? 0 : 1;
}

// a fatal error: one line on stderr (the kit's engine log; LIGGGHTS's screen is off) and in
// LIGGGHTS's log, then LIGGGHTS's own exit
#define SHPB_FATAL(msg) do { fprintf(stderr, "ERROR: fix shpb/model: %s\n", msg); fflush(stderr); \
                             error->all(FLERR, "fix shpb/model: " msg); } while (0)

inline uint64_t key(int a, int b) {
  if (a > b) std::swap(a, b);
  return (uint64_t(uint32_t(a)) << 32) | uint32_t(b);
}

class FixShpbModel : public Fix {
 public:
  FixShpbModel(LAMMPS* lmp, int narg, char** arg) : Fix(lmp, narg, arg) {
    if (comm->nprocs > 1)
      SHPB_FATAL("runs on one process only (the kit's add-on keeps its interaction state on one process; "
                 "docs/crosscheck.md)");
  }
  int setmask() override { return FixConst::POST_FORCE; }
  void setup(int vflag) override { post_force(vflag); }

  // ---- configuration (replicated, by atom tag) --------------------------------------------------
  int ntags = 0;
  std::vector<int> role;               // per tag (index tag-1)
  std::vector<double> mass, rad, inertia;
  std::vector<int> grainTags;          // model grain order
  std::vector<int> grainIndex;         // per tag: index in grainTags or -1
  int faceInc = 0, faceTr = 0;         // tags of the face elements (boxes), 0 = none
  double faceHalfX = 0, faceH = 0;
  double dt = 0, EF = 0, bm = 0, half = 0;
  double knGG = 0, ksGG = 0, tanGG = 0, knGF = 0, ksGF = 0, tanGF = 0;
  int gaugeI[2] = {0, 0}, gaugeT[2] = {0, 0};
  int inter_gi = -1, inter_gt = -1;    // indices of the gauge links
  int nsteps = 0, every = 1;
  double cellSize = 0;
  bool configured = false;

  std::vector<Inter> P;                // links and specimen bonds, fixed order (model order)
  std::vector<double> St, env;         // per bond
  std::vector<int> bondInter;          // per bond: index into P
  std::vector<char> alive;             // per bond
  std::unordered_map<uint64_t, int> hasInter;  // pair -> index in P of a persistent interaction still real
  std::map<uint64_t, Inter> C;         // dynamic contacts (grain-grain, grain-face, bar-bar)
  std::vector<std::pair<int, int>> barPairs;  // candidate bar-bar contacts (striker/incident, ...)
  std::vector<std::array<double, 3>> barPairK;

  // ---- state -----------------------------------------------------------------------------------
  bigint lastStep = -1;
  std::vector<double> cacheF, cacheT; // forces/torques added at lastStep, by tag (3 each)
  std::vector<double> theta;           // per grain
  double frictionWork = 0, failureLoss = 0;
  // ---- records ---------------------------------------------------------------------------------
  static const int NSIG = 8;           // eps_i eps_t P1 P2 x1 x2 v_i v_t
  std::vector<double> sig;             // nsteps x NSIG
  std::vector<double> fails;           // rows: t, bond, mode, N, tau
  static const int NEN = 12;
  std::vector<double> snapPos, snapVel, snapRot, snapEn;
  std::vector<unsigned char> snapIntact;
  int nsnap = 0;
  double maxUnbondedOverlap = 0;
  double lastP[2] = {0, 0};

  void set_local_atoms() {        // LIGGGHTS's rmass and radius exactly the model's
    for (int tag = 1; tag <= ntags; tag++) {
      int i = atom->map(tag);
      if (i < 0) continue;
      atom->rmass[i] = mass[tag - 1];
      atom->radius[i] = rad[tag - 1];
    }
  }
  void configure_done() {
    cacheF.assign(3 * (ntags + 1), 0.0);
    cacheT.assign(3 * (ntags + 1), 0.0);
    theta.assign(grainTags.size(), 0.0);
    sig.assign(size_t(nsteps) * NSIG, 0.0);
    nsnap = (nsteps - 1) / every + 1;
    size_t G = grainTags.size();
    snapPos.assign(nsnap * G * 2, 0.0); snapVel.assign(nsnap * G * 2, 0.0); snapRot.assign(nsnap * G, 0.0);
    snapEn.assign(nsnap * NEN, 0.0); snapIntact.assign(nsnap * St.size(), 0);
    configured = true;
  }

  // atom data by tag (serial: every atom is local)
  inline int loc(int tag) {
    int i = atom->map(tag);
    if (i < 0) SHPB_FATAL("an atom of an interaction is not on this process (lost from the box?)");
    return i;
  }
  inline V3 X(int i) { double** x = atom->x; return V3(x[i][0], x[i][1], x[i][2]); }
  inline V3 Vel(int i) { double** v = atom->v; return V3(v[i][0], v[i][1], v[i][2]); }
  inline V3 Om(int i) { double** w = atom->omega; return V3(w[i][0], w[i][1], w[i][2]); }

  // ---- YADE's geometry ---------------------------------------------------------------------------
  // ScGeom::precompute: rotation axes from the previous normal, then the new normal and the
  // shear increment; returns the shear increment
  V3 precompute(Inter& c, const V3& n, int i1, int i2, bool avoidRatcheting) {
    V3 orth, twist;
    V3 w1 = Om(i1), w2 = Om(i2);
    if (c.hasGeom) {
      orth = cross(c.normal, n);
      double angle = dt * 0.5 * dot(c.normal, w1 + w2);
      twist = angle * c.normal;
    }
    c.normal = n;
    V3 rv;
    if (avoidRatcheting) {
      // ScGeom::getIncidentVel with avoidGranularRatcheting: constant branches r n, and the
      // translational part scaled by alpha = (r1 + r2)/(r1 + r2 - pen) (a bond across a gap)
      double r1 = rad[c.t1 - 1], r2 = rad[c.t2 - 1];
      double alpha = (r1 + r2) / (r1 + r2 - c.pen);
      rv = (Vel(i2) - Vel(i1)) * alpha + cross(w2, -r2 * c.normal) - cross(w1, r1 * c.normal);
    } else {
      V3 c1x = c.cp - X(i1);
      V3 c2x = c.cp - X(i2);
      rv = (Vel(i2) + cross(w2, c2x)) - (Vel(i1) + cross(w1, c1x));
    }
    rv = rv - dot(c.normal, rv) * c.normal;
    V3 dus = rv * dt;
    // ScGeom::rotate on the stored shear force
    if (c.hasGeom) {
      V3& s = c.shear;
      s = s - cross(s, orth);
      s = s - cross(s, twist);          // (YADE does not project it back onto the tangent plane)
    }
    c.hasGeom = true;
    return dus;
  }

  // Ig2_Sphere_Sphere_ScGeom: geometry from the positions (no detection test: the caller did it)
  V3 geomSS(Inter& c, int i1, int i2) {
    V3 normal = X(i2) - X(i1);
    double norm = nrm(normal);
    normal = V3(normal.x / norm, normal.y / norm, normal.z / norm);
    double r1 = rad[c.t1 - 1], r2 = rad[c.t2 - 1];
    c.pen = r1 + r2 - norm;
    c.cp = X(i1) + (r1 - 0.5 * c.pen) * normal;
    return precompute(c, normal, i1, i2, true);
  }

  // Ig2_Box_Sphere_ScGeom, sphere outside the box (t1 = box of half extents (faceHalfX, faceH, faceH))
  // returns false if the sphere's centre is inside the box (not part of the model)
  double boxDepth(int i1, int i2, V3* cOnBox_box, V3* cOnBox_sphere, bool* inside) {
    V3 rel = X(i2) - X(i1);
    V3 c = rel;
    double ext[3] = {faceHalfX, faceH, faceH};
    double* cc[3] = {&c.x, &c.y, &c.z};
    *inside = true;
    for (int k = 0; k < 3; k++) {
      if (*cc[k] < -ext[k]) { *cc[k] = -ext[k]; *inside = false; }
      if (*cc[k] > ext[k]) { *cc[k] = ext[k]; *inside = false; }
    }
    *cOnBox_box = c;                  // identity orientation
    *cOnBox_sphere = c - rel;
    return rad[(atom->tag[i2]) - 1] - nrm(*cOnBox_sphere);
  }
  V3 geomBS(Inter& c, int i1, int i2) {
    V3 cb, cs; bool inside;
    double depth = boxDepth(i1, i2, &cb, &cs, &inside);
    if (inside) SHPB_FATAL("a grain's centre is inside a bar face");
    V3 pt1 = cb + X(i1);
    double l = nrm(cs);
    cs = V3(cs.x / l, cs.y / l, cs.z / l);
    V3 pt2 = X(i2) + cs * rad[c.t2 - 1];
    c.cp = 0.5 * (pt1 + pt2);
    c.pen = depth;
    return precompute(c, -cs, i1, i2, false);
  }

  // Law2_ScGeom6D_CohFrictPhys_CohesionMoment::go; false: the interaction is erased (no force)
  bool law(Inter& c, const V3& dus, int i1, int i2, double** f, double** tq, bool record) {
    if (c.fresh) { c.shear = V3(); c.fresh = false; }
    if (c.unpPending) { c.unp = c.pen; c.unpPending = false; }
    double un = c.pen;
    double Fn = c.kn * (un - c.unp);
    if ((-Fn) > c.normalAdhesion) return false;   // every interaction of the model is fragile
    c.fn = Fn * c.normal;
    V3& s = c.shear;
    s = s - c.ks * dus;
    double Fs = nrm(s);
    double maxFs = c.shearAdhesion;
    maxFs += Fn * c.tanphi;                        // cohesionDisablesFriction = false
    maxFs = std::max(0.0, maxFs);
    if (Fs > maxFs) {
      if (!c.cohesionBroken) {                     // never: links and bonds have adhesion 1e30
        c.cohesionBroken = true; c.normalAdhesion = 0; c.shearAdhesion = 0;
        maxFs = std::max(0.0, Fn * c.tanphi);
      }
      maxFs = maxFs / Fs;
      V3 trial = s;
      s = s * maxFs;
      double diss = dot((1 / c.ks) * (trial - s), s);
      if (diss > 0 && record) frictionWork += diss;
      if (Fn < 0) c.fn = V3();
    }
    V3 force = -c.fn - s;                          // on id1; -force on id2
    apply(c.t1, i1, force, c.cp - X(i1), f, tq);
    apply(c.t2, i2, -force, c.cp - X(i2), f, tq);
    return true;
  }
  inline void apply(int tag, int i, const V3& F, const V3& branch, double** f, double** tq) {
    V3 T = cross(branch, F);
    f[i][0] += F.x; f[i][1] += F.y; f[i][2] += F.z;
    double* cf = &cacheF[3 * tag];
    cf[0] += F.x; cf[1] += F.y; cf[2] += F.z;
    if (role[tag - 1] == R_GRAIN) {               // bar elements and faces do not rotate (YADE: blocked)
      tq[i][0] += T.x; tq[i][1] += T.y; tq[i][2] += T.z;
      double* ct = &cacheT[3 * tag];
      ct[0] += T.x; ct[1] += T.y; ct[2] += T.z;
    }
  }
  bool evaluate(Inter& c, double** f, double** tq) {
    int i1 = loc(c.t1), i2 = loc(c.t2);
    V3 dus = c.geom == SPHERE_SPHERE ? geomSS(c, i1, i2) : geomBS(c, i1, i2);
    return law(c, dus, i1, i2, f, tq, true);
  }

  double elastic(const Inter& c) const {
    double e = sqn(c.fn) / (2 * c.kn);
    if (c.ks > 0) e += sqn(c.shear) / (2 * c.ks);
    return e;
  }

  // yade_adapter.Scene.fail: the bond continues as a cohesionless contact
  void failBond(int b, double t, double N, double tau2) {
    Inter& c = P[bondInter[b]];
    double before = elastic(c);
    c.cohesionBroken = true; c.normalAdhesion = 0; c.shearAdhesion = 0; c.unp = 0;
    double un = c.pen;
    if (un > 0) {
      c.fn = c.normal * (c.kn * un);
      double cap = c.tanphi * c.kn * un;
      double n_ = nrm(c.shear);
      if (n_ > cap) c.shear = c.shear * (cap / n_);
    } else {
      c.fn = V3(); c.shear = V3();
    }
    failureLoss += before - elastic(c);
    alive[b] = 0;
    double tau = std::sqrt(tau2);
    int mode = failure_mode(N, tau, St[b], bm);
    fails.push_back(t); fails.push_back(b); fails.push_back(mode); fails.push_back(N); fails.push_back(tau);
  }

  // ---- one step ----------------------------------------------------------------------------------
  void post_force(int) override {
    if (!configured) SHPB_FATAL("not configured (shpb_configure_done)");
    double** f = atom->f;
    double** tq = atom->torque;
    bigint step = update->ntimestep;
    if (step == lastStep) {            // the setup of a later run at the same step: same forces again
      for (int tag = 1; tag <= ntags; tag++) {
        int i = atom->map(tag);
        if (i < 0) continue;
        const double* cf = &cacheF[3 * tag]; const double* ct = &cacheT[3 * tag];
        f[i][0] += cf[0]; f[i][1] += cf[1]; f[i][2] += cf[2];
        tq[i][0] += ct[0]; tq[i][1] += ct[1]; tq[i][2] += ct[2];
      }
      return;
    }
    if (step != lastStep + 1) SHPB_FATAL("time steps must follow one another");
    if (step >= nsteps) SHPB_FATAL("run past the configured number of steps");
    lastStep = step;
    std::fill(cacheF.begin(), cacheF.end(), 0.0);
    std::fill(cacheT.begin(), cacheT.end(), 0.0);
    // rotations: theta(it) = theta(it-1) + omega(it-1/2) dt
    if (step > 0)
      for (size_t g = 0; g < grainTags.size(); g++) theta[g] += atom->omega[loc(grainTags[g])][2] * dt;

    // persistent interactions (links, bonds), model order
    for (size_t k = 0; k < P.size(); k++) {
      Inter& c = P[k];
      if (!c.real) continue;
      if (!evaluate(c, f, tq)) {
        c.real = false;
        hasInter.erase(key(c.t1, c.t2));
      }
    }
    // new contacts
    detect();
    // dynamic contacts
    for (auto it = C.begin(); it != C.end();) {
      if (!evaluate(it->second, f, tq)) it = C.erase(it);
      else ++it;
    }
    double t = step * dt;
    // the kit's criterion on every intact bond (model order)
    for (size_t b = 0; b < St.size(); b++) {
      if (!alive[b]) continue;
      Inter& c = P[bondInter[b]];
      if (!c.real) continue;
      double N = c.kn * (c.unp - c.pen);
      double tau2 = sqn(c.shear);
      if (violated(N, tau2, St[b], env[b])) failBond(int(b), t, N, tau2);
    }
    record(step, f, tq);
    if (step == 0) start_leapfrog(f, tq);
  }

  // YADE's leapfrog takes the initial velocities as v(-1/2); LIGGGHTS's velocity Verlet as v(0).
  // After step 0's forces: v(0) = v(-1/2) + F(0) dt/(2m) (and the same for the grains' spin), so
  // that LIGGGHTS's first half kick gives YADE's v(1/2) = v(-1/2) + F(0) dt/m.
  void start_leapfrog(double** f, double** tq) {
    for (int tag = 1; tag <= ntags; tag++) {
      int i = loc(tag);
      double m = mass[tag - 1];
      atom->v[i][0] += f[i][0] * (dt / (2 * m));
      if (role[tag - 1] == R_GRAIN) {
        atom->v[i][1] += f[i][1] * (dt / (2 * m));
        atom->omega[i][2] += tq[i][2] * (dt / (2 * inertia[tag - 1]));
      }
    }
  }

  // new contacts: pairs that have no interaction and touch (YADE: |d|^2 <= (r1+r2)^2; depth >= 0)
  std::vector<int> cellHead, cellNext;
  void detect() {
    size_t G = grainTags.size();
    // bar-bar candidates
    for (size_t k = 0; k < barPairs.size(); k++) {
      int a = barPairs[k].first, b = barPairs[k].second;
      uint64_t kk = key(a, b);
      if (C.count(kk)) continue;
      V3 d = X(loc(b)) - X(loc(a));
      double rs = rad[a - 1] + rad[b - 1];
      if (rs * rs - sqn(d) < 0) continue;
      Inter c; c.t1 = a; c.t2 = b; c.geom = SPHERE_SPHERE; c.cls = C_CONTACTS;
      c.kn = barPairK[k][0]; c.ks = barPairK[k][1]; c.tanphi = barPairK[k][2];
      C.emplace(kk, c);
    }
    if (!G) return;
    // grain-face
    for (int side = 0; side < 2; side++) {
      int ft = side == 0 ? faceInc : faceTr;
      if (!ft) continue;
      int i1 = loc(ft);
      for (size_t g = 0; g < G; g++) {
        int gt = grainTags[g];
        V3 cb, cs; bool inside;
        double depth = boxDepth(i1, loc(gt), &cb, &cs, &inside);
        if (inside || depth < 0) continue;
        uint64_t kk = key(ft, gt);
        if (C.count(kk) || hasInter.count(kk)) continue;
        Inter c; c.t1 = ft; c.t2 = gt; c.geom = BOX_SPHERE; c.cls = C_CONTACTS;
        c.kn = knGF; c.ks = ksGF; c.tanphi = tanGF;
        C.emplace(kk, c);
      }
    }
    // grain-grain: cells of size >= the largest contact distance
    double xmin = 1e300, ymin = 1e300, xmax = -1e300, ymax = -1e300;
    std::vector<V3> xs(G);
    for (size_t g = 0; g < G; g++) {
      xs[g] = X(loc(grainTags[g]));
      xmin = std::min(xmin, xs[g].x); xmax = std::max(xmax, xs[g].x);
      ymin = std::min(ymin, xs[g].y); ymax = std::max(ymax, xs[g].y);
    }
    int nx = std::max(1, int((xmax - xmin) / cellSize) + 1), ny = std::max(1, int((ymax - ymin) / cellSize) + 1);
    if (double(nx) * ny > 4.0 * G + 64) {       // grains flung far apart: coarser cells
      double s = std::sqrt(double(nx) * ny / (4.0 * G + 64));
      nx = std::max(1, int(nx / s)); ny = std::max(1, int(ny / s));
    }
    double cx = (xmax - xmin) / nx + 1e-300, cy = (ymax - ymin) / ny + 1e-300;
    cellHead.assign(size_t(nx) * ny, -1);
    cellNext.assign(G, -1);
    std::vector<int> cell(G);
    for (size_t g = 0; g < G; g++) {
      int ix = std::min(nx - 1, int((xs[g].x - xmin) / cx)), iy = std::min(ny - 1, int((xs[g].y - ymin) / cy));
      cell[g] = iy * nx + ix;
      cellNext[g] = cellHead[cell[g]];
      cellHead[cell[g]] = int(g);
    }
    for (size_t g = 0; g < G; g++) {
      int ix = cell[g] % nx, iy = cell[g] / nx;
      for (int dy = -1; dy <= 1; dy++)
        for (int dx = -1; dx <= 1; dx++) {
          int jx = ix + dx, jy = iy + dy;
          if (jx < 0 || jy < 0 || jx >= nx || jy >= ny) continue;
          for (int h = cellHead[jy * nx + jx]; h >= 0; h = cellNext[h]) {
            if (size_t(h) <= g) continue;
            int a = grainTags[g], b = grainTags[h];
            double rs = rad[a - 1] + rad[b - 1];
            V3 d = xs[h] - xs[g];
            if (std::fabs(d.x) > rs || std::fabs(d.y) > rs) continue;
            int t1 = std::min(a, b), t2 = std::max(a, b);   // YADE's collider: id1 < id2
            V3 dd = X(loc(t2)) - X(loc(t1));
            if (rs * rs - sqn(dd) < 0) continue;
            uint64_t kk = key(a, b);
            if (C.count(kk) || hasInter.count(kk)) continue;
            Inter c; c.t1 = t1; c.t2 = t2; c.geom = SPHERE_SPHERE; c.cls = C_SPECIMEN;
            c.kn = knGG; c.ks = ksGG; c.tanphi = tanGG;
            C.emplace(kk, c);
          }
        }
    }
  }

  void record(bigint step, double** f, double**) {
    double* s = &sig[size_t(step) * NSIG];
    if (inter_gi >= 0) s[0] = -(P[inter_gi].kn * (P[inter_gi].pen - P[inter_gi].unp)) / EF;
    if (inter_gt >= 0) s[1] = -(P[inter_gt].kn * (P[inter_gt].pen - P[inter_gt].unp)) / EF;
    // P1, P2: x force of the grains on each face, compression positive (yade_adapter.face_force)
    double tot[2] = {0, 0};
    bool any = false;
    for (auto& kv : C) {
      const Inter& c = kv.second;
      if (c.geom != BOX_SPHERE) continue;
      any = true;
      double fx = (c.fn + c.shear).x;     // acts on id2 (the grain), minus on id1 (the face)
      tot[c.t1 == faceInc ? 0 : 1] += -fx;
    }
    (void)any;
    if (faceInc) {
      s[2] = -tot[0]; s[3] = tot[1];
    } else if (!barPairs.empty()) {       // no specimen: the bar-bar contact (incident -> transmitted)
      const auto& bp = barPairs.back();
      auto it = C.find(key(bp.first, bp.second));
      double fcomp = 0;
      if (it != C.end()) fcomp = it->second.kn * (it->second.pen - it->second.unp);  // compression +
      s[2] = s[3] = (barPairs.size() > 1) ? fcomp : 0.0;
    }
    int fi = loc(faceIncOrLast[0]), ft = loc(faceIncOrLast[1]);
    s[4] = atom->x[fi][0] + half; s[5] = atom->x[ft][0] - half;
    double hdt = dt * 0.5;
    double vi = 0, vt = 0;
    for (int k = 0; k < 2; k++) {
      int a = loc(gaugeI[k]), b = loc(gaugeT[k]);
      vi += atom->v[a][0] + f[a][0] * hdt / atom->rmass[a];
      vt += atom->v[b][0] + f[b][0] * hdt / atom->rmass[b];
    }
    s[6] = 0.5 * vi; s[7] = 0.5 * vt;
    if (step % every == 0) snapshot(int(step / every), f);
  }
  int faceIncOrLast[2] = {0, 0};          // incident face element, transmitted face element (tags)

  void snapshot(int k, double** f) {
    size_t G = grainTags.size();
    double** tq = atom->torque;
    for (size_t g = 0; g < G; g++) {
      int i = loc(grainTags[g]);
      double m = atom->rmass[i];
      snapPos[(k * G + g) * 2] = atom->x[i][0]; snapPos[(k * G + g) * 2 + 1] = atom->x[i][1];
      snapVel[(k * G + g) * 2] = atom->v[i][0] + f[i][0] * dt / (2 * m);
      snapVel[(k * G + g) * 2 + 1] = atom->v[i][1] + f[i][1] * dt / (2 * m);
      snapRot[k * G + g] = theta[g];
    }
    for (size_t b = 0; b < St.size(); b++) snapIntact[k * St.size() + b] = alive[b];
    double kin[4] = {0, 0, 0, 0};
    for (int tag = 1; tag <= ntags; tag++) {
      int i = loc(tag);
      double m = mass[tag - 1];
      double e;
      if (role[tag - 1] == R_GRAIN) {
        double v0x = atom->v[i][0], v0y = atom->v[i][1];
        double v1x = v0x + f[i][0] * dt / m, v1y = v0y + f[i][1] * dt / m;
        double I = inertia[tag - 1];
        double w0 = atom->omega[i][2], w1 = w0 + tq[i][2] * dt / I;
        e = 0.5 * m * (v0x * v1x + v0y * v1y) + 0.5 * I * w0 * w1;
      } else {
        double v0 = atom->v[i][0];
        e = 0.5 * m * v0 * (v0 + f[i][0] * dt / m);
      }
      kin[role[tag - 1] == R_GRAIN ? 2 : (role[tag - 1] == R_STRIKER ? 0 : (role[tag - 1] == R_INCIDENT ? 1 : 3))] += e;
    }
    double el[5] = {0, 0, 0, 0, 0};
    for (const Inter& c : P) if (c.real) el[c.cls] += elastic(c);
    for (auto& kv : C) el[kv.second.cls] += elastic(kv.second);
    double* E = &snapEn[k * NEN];
    E[0] = kin[0]; E[1] = kin[1]; E[2] = kin[2]; E[3] = kin[3];
    E[4] = el[C_STRIKER]; E[5] = el[C_INCIDENT]; E[6] = el[C_SPECIMEN]; E[7] = el[C_TRANSMITTED];
    E[8] = el[C_CONTACTS]; E[9] = frictionWork; E[10] = 0.0; E[11] = failureLoss;
    // monitor: grains that overlap without an interaction (must stay 0: every touching pair has one)
  }
};

Fix* creator(LAMMPS* lmp, int narg, char** arg) { return new FixShpbModel(lmp, narg, arg); }

FixShpbModel* fixp(void* p) { return static_cast<FixShpbModel*>(p); }

}  // namespace

// ---------------------------------------------------------------------------------------------------
// C interface (ctypes)
// ---------------------------------------------------------------------------------------------------
extern "C" {

const char* shpb_addon_version() { return "shpb/model 1"; }

int shpb_register(void* lmp) {
  LAMMPS* L = static_cast<LAMMPS*>(lmp);
  (*L->modify->fix_map)[std::string("shpb/model")] = &creator;
  return 0;
}

void* shpb_fix(void* lmp, const char* id) {
  LAMMPS* L = static_cast<LAMMPS*>(lmp);
  int i = L->modify->find_fix(id);
  if (i < 0) return nullptr;
  return dynamic_cast<FixShpbModel*>(L->modify->fix[i]);
}

// per tag (index tag-1): role (0 striker, 1 incident, 2 transmitted, 3 grain), mass [kg],
// radius [m], inertia [kg m^2]; grain tags in the model's order.  Sets LIGGGHTS's rmass and radius
// of every local atom to exactly these values.
int shpb_set_atoms(void* fp, int n, const int* role, const double* mass, const double* radius,
                   const double* inertia, int ng, const int* grains) {
  FixShpbModel* F = fixp(fp);
  F->ntags = n;
  F->role.assign(role, role + n); F->mass.assign(mass, mass + n); F->rad.assign(radius, radius + n);
  F->inertia.assign(inertia, inertia + n);
  F->grainTags.assign(grains, grains + ng);
  F->set_local_atoms();
  return 0;
}

// p: dt, EF, bm, a/2 (face offset), face half-thickness, face half-height, kn/ks/tan grain-grain,
//    kn/ks/tan grain-face, cell size;  q: n_steps, every, gauge inc (2 tags), gauge tr (2 tags),
//    incident face tag (0: none), transmitted face tag, incident last element, transmitted first
int shpb_set_params(void* fp, const double* p, const int* q) {
  FixShpbModel* F = fixp(fp);
  F->dt = p[0]; F->EF = p[1]; F->bm = p[2]; F->half = p[3]; F->faceHalfX = p[4]; F->faceH = p[5];
  F->knGG = p[6]; F->ksGG = p[7]; F->tanGG = p[8]; F->knGF = p[9]; F->ksGF = p[10]; F->tanGF = p[11];
  F->cellSize = p[12];
  F->nsteps = q[0]; F->every = q[1];
  F->gaugeI[0] = q[2]; F->gaugeI[1] = q[3]; F->gaugeT[0] = q[4]; F->gaugeT[1] = q[5];
  F->faceInc = q[6]; F->faceTr = q[7];
  F->faceIncOrLast[0] = q[8]; F->faceIncOrLast[1] = q[9];
  return 0;
}

// a persistent interaction (a bar link or a specimen bond; bond >= 0: its index in model order,
// with tensile limit St [N] and envelope (m-1) St [N]); stress-free at its first evaluation;
// gauge: 1 incident gauge link, 2 transmitted gauge link.  Returns its index.
int shpb_add_interaction(void* fp, int t1, int t2, int geom, int cls, int bond, double kn, double ks,
                         double tanphi, double adhesion, double St, double env, int gauge) {
  FixShpbModel* F = fixp(fp);
  Inter c; c.t1 = t1; c.t2 = t2; c.geom = geom; c.cls = cls; c.bond = bond;
  c.kn = kn; c.ks = ks; c.tanphi = tanphi; c.normalAdhesion = c.shearAdhesion = adhesion;
  c.cohesionBroken = false; c.unpPending = true; c.fresh = true;
  F->P.push_back(c);
  int idx = int(F->P.size()) - 1;
  F->hasInter[key(t1, t2)] = idx;
  if (bond >= 0) {
    if (int(F->St.size()) != bond) return -1;
    F->St.push_back(St); F->env.push_back(env); F->bondInter.push_back(idx); F->alive.push_back(1);
  }
  if (gauge == 1) F->inter_gi = idx;
  if (gauge == 2) F->inter_gt = idx;
  return idx;
}

// a pair of bar elements that may come into contact (striker -> incident; incident -> transmitted)
int shpb_add_bar_pair(void* fp, int t1, int t2, double kn, double ks, double tanphi) {
  FixShpbModel* F = fixp(fp);
  F->barPairs.push_back(std::make_pair(t1, t2));
  F->barPairK.push_back({kn, ks, tanphi});
  return 0;
}

int shpb_configure_done(void* fp) { fixp(fp)->configure_done(); return 0; }

// records: signals of steps [it0, it0+n) (rows of 8: eps_i eps_t P1 P2 x1 x2 v_i v_t)
long shpb_last_step(void* fp) { return long(fixp(fp)->lastStep); }
int shpb_signals(void* fp, int it0, int n, double* out) {
  FixShpbModel* F = fixp(fp);
  std::memcpy(out, &F->sig[size_t(it0) * FixShpbModel::NSIG], sizeof(double) * size_t(n) * FixShpbModel::NSIG);
  return 0;
}
int shpb_nfail(void* fp) { return int(fixp(fp)->fails.size() / 5); }
int shpb_failures(void* fp, int k0, int n, double* out) {
  FixShpbModel* F = fixp(fp);
  std::memcpy(out, &F->fails[size_t(k0) * 5], sizeof(double) * size_t(n) * 5);
  return 0;
}
int shpb_snapshot(void* fp, int k, double* pos, double* vel, double* rot, unsigned char* intact, double* en) {
  FixShpbModel* F = fixp(fp);
  size_t G = F->grainTags.size(), B = F->St.size();
  std::memcpy(pos, &F->snapPos[k * G * 2], sizeof(double) * G * 2);
  std::memcpy(vel, &F->snapVel[k * G * 2], sizeof(double) * G * 2);
  std::memcpy(rot, &F->snapRot[k * G], sizeof(double) * G);
  if (B) std::memcpy(intact, &F->snapIntact[k * B], B);
  std::memcpy(en, &F->snapEn[k * FixShpbModel::NEN], sizeof(double) * FixShpbModel::NEN);
  return 0;
}
// the criterion as the fix applies it (tests: the grid against shpbkit/criterion.py)
int shpb_criterion(int n, const double* N, const double* tau2, const double* St, double bm, int* fail, int* mode) {
  for (int k = 0; k < n; k++) {
    fail[k] = violated(N[k], tau2[k], St[k], bm * St[k]) ? 1 : 0;
    mode[k] = failure_mode(N[k], std::sqrt(tau2[k]), St[k], bm);
  }
  return 0;
}
int shpb_ncontacts(void* fp) { return int(fixp(fp)->C.size()); }
// state of one persistent interaction (tests): pen, unp, normal force (3), shear force (3), real
int shpb_interaction_state(void* fp, int idx, double* out) {
  FixShpbModel* F = fixp(fp);
  const Inter& c = F->P[idx];
  out[0] = c.pen; out[1] = c.unp; out[2] = c.fn.x; out[3] = c.fn.y; out[4] = c.fn.z;
  out[5] = c.shear.x; out[6] = c.shear.y; out[7] = c.shear.z; out[8] = c.real ? 1 : 0;
  return 0;
}

}  // extern "C"
