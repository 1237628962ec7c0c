"""
The benchmark: `arm-ftc bench` (run) and the split of a step into middleware and nodes (split).

It sits above the runner and the analysis, which it times; nothing in the package imports it
but the command line.
"""

# The examples `arm-ftc bench` times (its --example choices), config/<name>.yaml each.
EXAMPLES = ('example1_proposed', 'example2_proposed')
