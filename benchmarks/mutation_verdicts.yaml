# One line per surviving mutant of benchmarks/mutation.py: why it may live (equivalent), or which test
# now kills it. Keys are mutmut's mutant names; the report shows each diff beside its verdict.

# algos/maths.py
algos.maths.x_backtracking_line_search__mutmut_1: "equivalent in use: the default backtrack is never used, TRPO passes algo.line_search_backtrack (validated in (0, 1))"
algos.maths.x_backtracking_line_search__mutmut_2: "equivalent in use: TRPO passes algo.line_search_steps"
algos.maths.x_conjugate_gradient__mutmut_1: "equivalent in use: TRPO passes algo.cg_iters"
algos.maths.x_conjugate_gradient__mutmut_13: "equivalent: differs only when the squared residual equals the tolerance exactly"
algos.maths.x_explained_variance__mutmut_7: "equivalent: float('NAN') is NaN"
algos.maths.x_flat_grad__mutmut_1: "equivalent: retaining the graph by default only keeps memory longer"
algos.maths.x_flat_grad__mutmut_2: "equivalent in values: a graph of the gradient is built but nothing differentiates it (TRPO builds its own for the Fisher product)"
algos.maths.x_flat_grad__mutmut_27: "equivalent: grads and params always have the same length (autograd returns one gradient per input)"
algos.maths.x_flat_grad__mutmut_30: "equivalent: as mutmut_27"
algos.maths.x_flat_grad__mutmut_31: "equivalent: as mutmut_27"
algos.maths.x_gae__mutmut_7: "message wording only (the shape check itself is tested)"
algos.maths.x_gae__mutmut_8: "message wording only"
algos.maths.x_polyak_update__mutmut_18: "equivalent: tau = 1 then goes through lerp with weight 1, which returns the end point bitwise"
algos.maths.x_polyak_update__mutmut_22: "equivalent: lerp with weight 0 returns the start bitwise"
