"""Visual similarity (§2): the six pair features and their kernels, candidate pruning, labels, the classifier, D and T, the transition graph."""
