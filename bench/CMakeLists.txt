# benchmarks (added with the components they measure)
