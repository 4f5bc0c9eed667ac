sabo_module(NAME hbp SOURCES hbp.cpp)
