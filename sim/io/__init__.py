"""Floor 4, every input and exchange format: scenario files (:mod:`.scenario`, with the field tables of
:mod:`.schema`), TLE/OMM catalogues (:mod:`.tle`, :mod:`.imports`), CCSDS messages (:mod:`.ccsds`) and the
`keepsim propagate` input (:mod:`.propagate_input`)."""
