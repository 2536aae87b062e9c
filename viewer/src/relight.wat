;; PRT Bake viewer: the relight product, radiance = transfer . light, per vertex, in SIMD.
;; Rebuilt into relight.wasm by build-wasm.mjs (npm's wabt); the test checks that they agree.
;; Memory: the caller places the packed transfer at $t, the light at $l as n2 rows of
;; [r, g, b, 0] (16 bytes each) and gets [r, g, b] per vertex at $o (12 bytes apart; the
;; last store writes 4 bytes past the end, which the caller leaves free).
;; Four vertices per pass: four independent sums (one sum's chain of n2 dependent adds
;; would bound the loop by the add's latency) sharing each load of a light row. The two
;; functions differ only in the coefficient's width and load (a shared body behind a
;; call, which V8 does not inline here, ran ten times slower).
(module
  (memory (export "memory") 1)
  ;; out[v] = sum_j splat(T[v*n2 + j])    (grey transfer: one value for r, g and b) * L[j]
  (func (export "grey") (param $t i32) (param $l i32) (param $o i32) (param $count i32) (param $n2 i32)
    (local $stride i32) (local $end i32) (local $end4 i32) (local $j i32) (local $lj i32) (local $tj i32)
    (local $row v128) (local $a0 v128) (local $a1 v128) (local $a2 v128) (local $a3 v128)
    (local.set $stride (i32.mul (local.get $n2) (i32.const 4)))  ;; bytes of one vertex's transfer
    (local.set $end (i32.add (local.get $o) (i32.mul (local.get $count) (i32.const 12))))
    (local.set $end4 (i32.add (local.get $o)
      (i32.mul (i32.and (local.get $count) (i32.const -4)) (i32.const 12))))
    (block $quads (loop $quad
      (br_if $quads (i32.ge_u (local.get $o) (local.get $end4)))
      (local.set $a0 (v128.const f32x4 0 0 0 0)) (local.set $a1 (v128.const f32x4 0 0 0 0))
      (local.set $a2 (v128.const f32x4 0 0 0 0)) (local.set $a3 (v128.const f32x4 0 0 0 0))
      (local.set $j (local.get $n2)) (local.set $lj (local.get $l)) (local.set $tj (local.get $t))
      (loop $coef
        (local.set $row (v128.load (local.get $lj)))
        (local.set $a0 (f32x4.add (local.get $a0) (f32x4.mul (local.get $row) (v128.load32_splat (local.get $tj)))))
        (local.set $a1 (f32x4.add (local.get $a1) (f32x4.mul (local.get $row)
          (v128.load32_splat (i32.add (local.get $tj) (local.get $stride))))))
        (local.set $a2 (f32x4.add (local.get $a2) (f32x4.mul (local.get $row)
          (v128.load32_splat (i32.add (local.get $tj) (i32.shl (local.get $stride) (i32.const 1)))))))
        (local.set $a3 (f32x4.add (local.get $a3) (f32x4.mul (local.get $row)
          (v128.load32_splat (i32.add (local.get $tj) (i32.mul (local.get $stride) (i32.const 3)))))))
        (local.set $tj (i32.add (local.get $tj) (i32.const 4)))
        (local.set $lj (i32.add (local.get $lj) (i32.const 16)))
        (local.set $j (i32.sub (local.get $j) (i32.const 1)))
        (br_if $coef (local.get $j)))
      ;; in order: each 16-byte store's 4th lane is overwritten by the next vertex
      (v128.store (local.get $o) (local.get $a0))
      (v128.store offset=12 (local.get $o) (local.get $a1))
      (v128.store offset=24 (local.get $o) (local.get $a2))
      (v128.store offset=36 (local.get $o) (local.get $a3))
      (local.set $o (i32.add (local.get $o) (i32.const 48)))
      (local.set $t (i32.add (local.get $t) (i32.shl (local.get $stride) (i32.const 2))))
      (br $quad)))
    (block $done (loop $vertex  ;; the last count % 4 vertices, one at a time
      (br_if $done (i32.ge_u (local.get $o) (local.get $end)))
      (local.set $a0 (v128.const f32x4 0 0 0 0))
      (local.set $j (local.get $n2)) (local.set $lj (local.get $l))
      (loop $coef
        (local.set $a0 (f32x4.add (local.get $a0) (f32x4.mul (v128.load (local.get $lj)) (v128.load32_splat (local.get $t)))))
        (local.set $t (i32.add (local.get $t) (i32.const 4)))
        (local.set $lj (i32.add (local.get $lj) (i32.const 16)))
        (local.set $j (i32.sub (local.get $j) (i32.const 1)))
        (br_if $coef (local.get $j)))
      (v128.store (local.get $o) (local.get $a0))
      (local.set $o (i32.add (local.get $o) (i32.const 12)))
      (br $vertex))))

  ;; out[v] = sum_j T[v*n2*3 + 3j .. +3]    (RGB transfer: the load's 4th lane meets L's 0) * L[j]
  (func (export "rgb") (param $t i32) (param $l i32) (param $o i32) (param $count i32) (param $n2 i32)
    (local $stride i32) (local $end i32) (local $end4 i32) (local $j i32) (local $lj i32) (local $tj i32)
    (local $row v128) (local $a0 v128) (local $a1 v128) (local $a2 v128) (local $a3 v128)
    (local.set $stride (i32.mul (local.get $n2) (i32.const 12)))  ;; bytes of one vertex's transfer
    (local.set $end (i32.add (local.get $o) (i32.mul (local.get $count) (i32.const 12))))
    (local.set $end4 (i32.add (local.get $o)
      (i32.mul (i32.and (local.get $count) (i32.const -4)) (i32.const 12))))
    (block $quads (loop $quad
      (br_if $quads (i32.ge_u (local.get $o) (local.get $end4)))
      (local.set $a0 (v128.const f32x4 0 0 0 0)) (local.set $a1 (v128.const f32x4 0 0 0 0))
      (local.set $a2 (v128.const f32x4 0 0 0 0)) (local.set $a3 (v128.const f32x4 0 0 0 0))
      (local.set $j (local.get $n2)) (local.set $lj (local.get $l)) (local.set $tj (local.get $t))
      (loop $coef
        (local.set $row (v128.load (local.get $lj)))
        (local.set $a0 (f32x4.add (local.get $a0) (f32x4.mul (local.get $row) (v128.load (local.get $tj)))))
        (local.set $a1 (f32x4.add (local.get $a1) (f32x4.mul (local.get $row)
          (v128.load (i32.add (local.get $tj) (local.get $stride))))))
        (local.set $a2 (f32x4.add (local.get $a2) (f32x4.mul (local.get $row)
          (v128.load (i32.add (local.get $tj) (i32.shl (local.get $stride) (i32.const 1)))))))
        (local.set $a3 (f32x4.add (local.get $a3) (f32x4.mul (local.get $row)
          (v128.load (i32.add (local.get $tj) (i32.mul (local.get $stride) (i32.const 3)))))))
        (local.set $tj (i32.add (local.get $tj) (i32.const 12)))
        (local.set $lj (i32.add (local.get $lj) (i32.const 16)))
        (local.set $j (i32.sub (local.get $j) (i32.const 1)))
        (br_if $coef (local.get $j)))
      ;; in order: each 16-byte store's 4th lane is overwritten by the next vertex
      (v128.store (local.get $o) (local.get $a0))
      (v128.store offset=12 (local.get $o) (local.get $a1))
      (v128.store offset=24 (local.get $o) (local.get $a2))
      (v128.store offset=36 (local.get $o) (local.get $a3))
      (local.set $o (i32.add (local.get $o) (i32.const 48)))
      (local.set $t (i32.add (local.get $t) (i32.shl (local.get $stride) (i32.const 2))))
      (br $quad)))
    (block $done (loop $vertex  ;; the last count % 4 vertices, one at a time
      (br_if $done (i32.ge_u (local.get $o) (local.get $end)))
      (local.set $a0 (v128.const f32x4 0 0 0 0))
      (local.set $j (local.get $n2)) (local.set $lj (local.get $l))
      (loop $coef
        (local.set $a0 (f32x4.add (local.get $a0) (f32x4.mul (v128.load (local.get $lj)) (v128.load (local.get $t)))))
        (local.set $t (i32.add (local.get $t) (i32.const 12)))
        (local.set $lj (i32.add (local.get $lj) (i32.const 16)))
        (local.set $j (i32.sub (local.get $j) (i32.const 1)))
        (br_if $coef (local.get $j)))
      (v128.store (local.get $o) (local.get $a0))
      (local.set $o (i32.add (local.get $o) (i32.const 12)))
      (br $vertex))))
)
