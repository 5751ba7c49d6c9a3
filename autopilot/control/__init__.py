"""Controllers: the paper's composite HSMO controller and its traditional baseline, and what
they are built from (observers, position and attitude laws, the mixer)."""
