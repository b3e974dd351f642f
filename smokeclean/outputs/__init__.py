"""What a run writes: the clean and smoke clouds of each scan or map, its JSON report and
Weibull figure (:mod:`.files`, :mod:`.report`, :mod:`.weibull_figure`), and a batch session's
summary (:mod:`.session_summary`)."""
