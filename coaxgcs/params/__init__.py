"""Vehicle parameters: the sans-IO client (:mod:`.client`), wire encodings (:mod:`.encoding`),
``.parm`` files (:mod:`.parmfile`) and the controller's gain upload (:mod:`.gains`)."""
