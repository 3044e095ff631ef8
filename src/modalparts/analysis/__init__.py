"""The shape's modal analysis (Secs. 3-4 of Huang et al. 2009): the neighbourhood graph, the
as-rigid-as-possible energy and its Hessian, the low modes, their articulation, and the rigid
fits and local errors that every later stage measures parts with."""
