"""What a run gives: its arrays and npz (``result``), read back as untrusted input
(``result_file``), its metrics (``metrics``) and its figure (``plot``)."""
