//! Which subdomains a deposit or a set of augmentation balls touches, with
//! epoch marks so that each is listed once.

use super::FieldHost;
use crate::field::Ball;

impl FieldHost {
    fn next_epoch(&mut self) -> u32 {
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.mark.iter_mut().for_each(|m| *m = 0);
            self.epoch = 1;
        }
        self.epoch
    }

    /// Subdomains meeting any of the voxel boxes `[b0, b0 + bn)`.
    pub(in crate::field::gpu) fn subdomains_of_boxes(
        &mut self,
        boxes: &[([u32; 3], [u32; 3])],
    ) -> Vec<u32> {
        let ep = self.next_epoch();
        let side = self.subs.side as u32;
        let m = self.subs.m;
        let mut out = Vec::new();
        for &(b0, bn) in boxes {
            if bn.contains(&0) {
                continue;
            }
            let lo: [u32; 3] = std::array::from_fn(|a| b0[a] / side);
            let hi: [u32; 3] = std::array::from_fn(|a| (b0[a] + bn[a] - 1) / side);
            for sz in lo[2]..=hi[2] {
                for sy in lo[1]..=hi[1] {
                    for sx in lo[0]..=hi[0] {
                        let j = ((sz as usize * m[1] + sy as usize) * m[0]) + sx as usize;
                        if self.mark[j] != ep {
                            self.mark[j] = ep;
                            out.push(j as u32);
                        }
                    }
                }
            }
        }
        out
    }

    /// Subdomains with a voxel centre possibly inside one of `balls`.
    pub(in crate::field::gpu) fn subdomains_of_balls(&mut self, balls: &[Ball]) -> Vec<u32> {
        let ep = self.next_epoch();
        let g = &self.grid;
        let side = self.subs.side;
        let m = self.subs.m;
        let l = side as f64 * g.h;
        let mut out = Vec::new();
        for b in balls {
            let mut lo = [0usize; 3];
            let mut hi = [0usize; 3];
            let mut empty = false;
            for a in 0..3 {
                match g.span(a, b.centre[a] - b.radius, b.centre[a] + b.radius) {
                    Some((i0, i1)) => {
                        lo[a] = i0 / side;
                        hi[a] = i1 / side;
                    }
                    None => empty = true,
                }
            }
            if empty {
                continue;
            }
            for sz in lo[2]..=hi[2] {
                for sy in lo[1]..=hi[1] {
                    for sx in lo[0]..=hi[0] {
                        // Distance from the centre to the box of the subdomain's voxel centres.
                        let d2: f64 = [sx, sy, sz]
                            .iter()
                            .zip(g.min.iter().zip(&b.centre))
                            .map(|(&s, (&lo, &c))| {
                                let c0 = lo + s as f64 * l + 0.5 * g.h;
                                let c1 = c0 + l - g.h;
                                let d = (c0 - c).max(c - c1).max(0.0);
                                d * d
                            })
                            .sum();
                        if d2 > b.radius * b.radius * (1.0 + 1e-9) + 1e-9 {
                            continue;
                        }
                        let j = (sz * m[1] + sy) * m[0] + sx;
                        if self.mark[j] != ep {
                            self.mark[j] = ep;
                            out.push(j as u32);
                        }
                    }
                }
            }
        }
        out
    }
}
