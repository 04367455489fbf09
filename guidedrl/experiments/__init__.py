"""Experiments: study files (:mod:`.study`), the runner that trains many runs here or on
Ray (:mod:`.runner`), the one run-directory reader (:mod:`.runs`), reports
(:mod:`.report`) and learning-curve plots (:mod:`.plots`)."""
