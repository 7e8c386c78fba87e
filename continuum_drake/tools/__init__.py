"""The tools, the top layer beside ``diagrams/``: ``bench`` (``make bench``), ``report`` (the
reproduction report), ``components`` (the generated component table) and ``cli`` (the
``continuum-drake`` command). Nothing in the library or the experiments imports them."""
