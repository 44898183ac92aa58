// The kit's per-step kernel for YADE runs (yade_scripts/kernel.py): the parabolic criterion on the
// intact bonds, read straight from YADE's memory through the bond view's indices
// (yade_scripts/bond_view.py).  No YADE header: it only reads doubles at the offsets the view found
// and checked.  The same IEEE operations, in the same order, as the numpy path it replaces
// (compiled with -ffp-contract=off: no fused multiply-add), so the same bits; tested.
//
// Copyright the SHPB DEM study kit's authors; GPL-2.0-or-later, as the rest of the kit's engine code.
#include <cstdint>

extern "C" {

// For k < n: pen[k] = base[idx[k]], shear (x, y, z) = base[idx[n+k]], base[idx[2n+k]], base[idx[3n+k]],
// tau2[k] = x*x + (y*y + z*z) (Eigen's order), N = kn[k] (unp[k] - pen[k]) (tension positive), and
// bad[k] = tau2 >= env[k] (St[k] - N) (postprocess/criterion.py: the whole criterion in one test).
// Returns the number of bad bonds.
long shpb_yade_check(const double* base, const int64_t* idx, long n, const double* kn, const double* unp,
                     const double* St, const double* env, double* pen, double* tau2, unsigned char* bad) {
  long count = 0;
  for (long k = 0; k < n; k++) {
    const double p = base[idx[k]];
    const double x = base[idx[n + k]], y = base[idx[2 * n + k]], z = base[idx[3 * n + k]];
    const double t = x * x + (y * y + z * z);
    const double N = kn[k] * (unp[k] - p);
    const unsigned char b = t >= env[k] * (St[k] - N);
    pen[k] = p;
    tau2[k] = t;
    bad[k] = b;
    count += b;
  }
  return count;
}

const char* shpb_yade_kernel_version() { return "shpb-yade-kernel 1"; }

}  // extern "C"
