banyan_add_test(test_sph_problems sph test_sod.cpp test_conservation.cpp test_sedov.cpp test_deterministic.cpp test_noh_gresho.cpp
                test_conduction_switch.cpp test_viscosity_switch.cpp)
banyan_add_test(test_sph_instabilities sph test_kelvin_helmholtz.cpp)
