"""What a run writes: the clean and smoke clouds of each scan, its JSON report and Weibull
figure (:mod:`.files`, :mod:`.report`, :mod:`.weibull_figure`), and the plain-text tables of
evaluations and benchmarks (:mod:`.tables`)."""
